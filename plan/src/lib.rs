//! roam's global planner (PAPER.md §4): a probabilistic roadmap whose edges are
//! judged by the learned critic (eq. 27), followed hop by hop with the local RL
//! policy; and POMDP belief-space compression (PAPER.md §2).
