//! The lidar navigation simulator of docs/paper.md §2: geometry and occupancy grids,
//! ROS maps, the world, the lidar, the differential-drive robot, scenes, the
//! reward of eq. 19, the [`NavEnv`] environment and an SVG renderer.

pub mod animate;
pub mod diff_drive;
pub mod geometry;
pub mod grid;
pub mod lidar;
pub mod nav_env;
pub mod picture;
pub mod render;
pub mod reward;
pub mod ros_map;
pub mod scene;
pub mod world;

pub use animate::{AnimFrame, render_animated_svg};
pub use diff_drive::{DiffDrive, DiffDriveConfig, RobotState};
pub use geometry::{Shape, Vec2};
pub use grid::{Cell, OccupancyGrid};
pub use lidar::{Lidar, LidarConfig};
pub use nav_env::{NavConfig, NavEnv};
pub use render::{SvgOverlay, render_svg};
pub use reward::RewardConfig;
pub use scene::Scene;
pub use world::{Arena, Motion, MovingObstacle, World};
