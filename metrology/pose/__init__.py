"""The relative pose of the two parts: the mating plane (``datum``), Eqs. 4–5 with their covariance
(``relative``), and pose.json's writer and reader (``pose_file``).
"""
