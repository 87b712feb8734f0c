//! The learner role: ingests transitions into the replay, runs TD3 (or DDPG /
//! Double DQN) continuously, publishes versioned weights and writes checkpoints.
