"""The learned planner: the Q-network (torch, for training), its numpy twin (what planning runs), the
framed network of the two-axis env, the weights files, rollouts and beam search, and the DQN trainer.
"""
