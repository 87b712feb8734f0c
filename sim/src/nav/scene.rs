//! Scenes: the worlds of docs/paper.md §3 as TOML data files, loaded into a [`World`].
//!
//! Scenes 1–4 live in `sim/scenes/scene{1,2,3,4}.toml` (1–3 the paper's, no small
//! obstacle in 1 and 3; 4 roam's thin-post scene) and are compiled into the
//! binary (`include_str!`), so [`Scene::builtin`] needs no files. Any other scene
//! loads from a path ([`Scene::load`]); a scene may instead (or also) name a ROS
//! `map_server` map (`map = "maps/office.yaml"`, relative to the scene file), and
//! [`Scene::from_ros_map`] turns a bare `map.yaml` into a scene.
//!
//! Format (every key checked; unknown keys are errors):
//!
//! ```toml
//! name = "Scene 1"
//! description = "..."
//! arena = { width = 8.0, height = 8.0 }        # walls of [0, w] × [0, h], metres
//! # map = "office.yaml"                         # optional ROS map
//! [[obstacles]]
//! kind = "circle"                               # circle | rect | segment | polygon
//! center = [2.0, 5.5]
//! radius = 0.5
//! [[obstacles]]
//! kind = "rect"
//! center = [5.5, 5.5]
//! size = [1.0, 0.6]                             # width, height
//! angle_deg = 30.0                              # optional, counter-clockwise
//! [[obstacles]]
//! kind = "segment"
//! from = [1.0, 3.0]
//! to = [2.0, 3.0]
//! [[obstacles]]
//! kind = "polygon"
//! points = [[4.0, 4.0], [5.0, 4.0], [4.5, 5.0]]
//! [[moving]]
//! kind = "ping_pong"                            # ping_pong | orbit
//! radius = 0.25
//! from = [1.0, 4.0]
//! to = [7.0, 4.0]
//! speed = 0.3                                   # m/s
//! # kind = "orbit": center, orbit_radius, angular_speed (rad/s), phase_deg
//! ```

use super::geometry::{Polygon, Rect, Shape, Vec2};
use super::ros_map::load_ros_map;
use super::world::{Arena, Motion, MovingObstacle, World};
use crate::error::SimError;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const SCENE1: &str = include_str!("../../scenes/scene1.toml");
const SCENE2: &str = include_str!("../../scenes/scene2.toml");
const SCENE3: &str = include_str!("../../scenes/scene3.toml");
const SCENE4: &str = include_str!("../../scenes/scene4.toml");

/// A named world.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    pub description: String,
    pub world: World,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    name: String,
    #[serde(default)]
    description: String,
    arena: Option<ArenaSpec>,
    map: Option<PathBuf>,
    #[serde(default)]
    obstacles: Vec<ObstacleSpec>,
    #[serde(default)]
    moving: Vec<MovingSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ArenaSpec {
    width: f64,
    height: f64,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum ObstacleSpec {
    Circle {
        center: [f64; 2],
        radius: f64,
    },
    Rect {
        center: [f64; 2],
        size: [f64; 2],
        #[serde(default)]
        angle_deg: f64,
    },
    Segment {
        from: [f64; 2],
        to: [f64; 2],
    },
    Polygon {
        points: Vec<[f64; 2]>,
    },
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum MovingSpec {
    PingPong {
        radius: f64,
        from: [f64; 2],
        to: [f64; 2],
        speed: f64,
    },
    Orbit {
        radius: f64,
        center: [f64; 2],
        orbit_radius: f64,
        angular_speed: f64,
        #[serde(default)]
        phase_deg: f64,
    },
}

/// Largest arena side accepted (metres): bigger is almost surely a unit mistake.
const MAX_SIDE: f64 = 1000.0;

impl Scene {
    /// Scene 1, 2, 3 or 4 (docs/paper.md §3) (embedded in the binary).
    pub fn builtin(n: u32) -> Result<Scene, SimError> {
        let text = match n {
            1 => SCENE1,
            2 => SCENE2,
            3 => SCENE3,
            4 => SCENE4,
            _ => return Err(SimError::config("scene", n, "1, 2, 3 or 4")),
        };
        Scene::from_toml_str(text, Path::new(&format!("<builtin>/scene{n}.toml")), None)
    }

    /// The TOML text of a built-in scene (for tools that show or copy it).
    pub fn builtin_source(n: u32) -> Option<&'static str> {
        [SCENE1, SCENE2, SCENE3, SCENE4].get((n as usize).wrapping_sub(1)).copied()
    }

    /// Loads a scene file; a `map` it names is resolved relative to the file.
    pub fn load(path: &Path) -> Result<Scene, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| SimError::Io { path: path.to_path_buf(), source })?;
        Scene::from_toml_str(&text, path, path.parent())
    }

    /// A scene made of a ROS `map_server` map alone (its extent bounds the world).
    pub fn from_ros_map(yaml: &Path) -> Result<Scene, SimError> {
        let grid = load_ros_map(yaml)?;
        Ok(Scene {
            name: format!("ROS map {}", yaml.display()),
            description: format!("{}×{} cells of {} m", grid.width(), grid.height(), grid.resolution()),
            world: World::new(None, vec![], vec![], Some(Arc::new(grid))),
        })
    }

    /// Parses scene TOML. `path` names the source in errors; `base` resolves a
    /// relative `map` (a built-in scene has none).
    pub fn from_toml_str(text: &str, path: &Path, base: Option<&Path>) -> Result<Scene, SimError> {
        let file: SceneFile = toml::from_str(text).map_err(|e| {
            let key = e.span().map(|s| locate(text, s.start)).unwrap_or_else(|| "(document)".to_string());
            SimError::format(path, key, e.message().to_string())
        })?;
        let bad = |key: String, msg: String| SimError::format(path, key, msg);
        let finite2 = |key: String, v: [f64; 2]| -> Result<Vec2, SimError> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(Vec2::new(v[0], v[1]))
            } else {
                Err(bad(key, format!("{v:?} is not finite; allowed: finite numbers")))
            }
        };
        let positive = |key: String, v: f64, max: f64| -> Result<f64, SimError> {
            if v > 0.0 && v <= max {
                Ok(v)
            } else {
                Err(bad(key, format!("value {v} out of range; allowed: (0, {max}]")))
            }
        };

        let arena = match &file.arena {
            Some(a) => {
                let w = positive("arena.width".into(), a.width, MAX_SIDE)?;
                let h = positive("arena.height".into(), a.height, MAX_SIDE)?;
                Some(Arena { min: Vec2::new(0.0, 0.0), max: Vec2::new(w, h) })
            }
            None => None,
        };
        let grid = match &file.map {
            Some(m) => {
                let p = match base {
                    Some(dir) if m.is_relative() => dir.join(m),
                    _ if m.is_relative() => {
                        return Err(bad(
                            "map".into(),
                            "a built-in scene cannot name a relative map file".into(),
                        ));
                    }
                    _ => m.clone(),
                };
                Some(Arc::new(load_ros_map(&p)?))
            }
            None => None,
        };
        if arena.is_none() && grid.is_none() {
            return Err(bad("arena".into(), "missing: a scene needs `arena` or `map` (or both)".into()));
        }

        let mut shapes = Vec::with_capacity(file.obstacles.len());
        for (k, o) in file.obstacles.iter().enumerate() {
            let key = |field: &str| format!("obstacles[{k}].{field}");
            shapes.push(match o {
                ObstacleSpec::Circle { center, radius } => Shape::Circle {
                    center: finite2(key("center"), *center)?,
                    radius: positive(key("radius"), *radius, MAX_SIDE)?,
                },
                ObstacleSpec::Rect { center, size, angle_deg } => {
                    if !angle_deg.is_finite() {
                        return Err(bad(key("angle_deg"), format!("{angle_deg} is not finite")));
                    }
                    let c = finite2(key("center"), *center)?;
                    let sx = positive(key("size[0]"), size[0], MAX_SIDE)?;
                    let sy = positive(key("size[1]"), size[1], MAX_SIDE)?;
                    Shape::Rect(Rect::new(c, Vec2::new(sx, sy), angle_deg.to_radians()))
                }
                ObstacleSpec::Segment { from, to } => {
                    let a = finite2(key("from"), *from)?;
                    let b = finite2(key("to"), *to)?;
                    if a == b {
                        return Err(bad(key("to"), "segment has zero length; allowed: to ≠ from".into()));
                    }
                    Shape::Segment { a, b }
                }
                ObstacleSpec::Polygon { points } => {
                    if points.len() < 3 {
                        return Err(bad(
                            key("points"),
                            format!("{} points; allowed: at least 3", points.len()),
                        ));
                    }
                    let vertices = points
                        .iter()
                        .enumerate()
                        .map(|(i, p)| finite2(key(&format!("points[{i}]")), *p))
                        .collect::<Result<Vec<_>, _>>()?;
                    Shape::Polygon(Polygon { vertices })
                }
            });
        }

        let mut moving = Vec::with_capacity(file.moving.len());
        for (k, m) in file.moving.iter().enumerate() {
            let key = |field: &str| format!("moving[{k}].{field}");
            moving.push(match m {
                MovingSpec::PingPong { radius, from, to, speed } => {
                    if !(speed.is_finite() && *speed >= 0.0) {
                        return Err(bad(key("speed"), format!("value {speed} out of range; allowed: ≥ 0")));
                    }
                    MovingObstacle {
                        radius: positive(key("radius"), *radius, MAX_SIDE)?,
                        motion: Motion::PingPong {
                            from: finite2(key("from"), *from)?,
                            to: finite2(key("to"), *to)?,
                            speed: *speed,
                        },
                    }
                }
                MovingSpec::Orbit { radius, center, orbit_radius, angular_speed, phase_deg } => {
                    if !angular_speed.is_finite() || !phase_deg.is_finite() {
                        return Err(bad(
                            key("angular_speed"),
                            "angular_speed and phase_deg must be finite".into(),
                        ));
                    }
                    MovingObstacle {
                        radius: positive(key("radius"), *radius, MAX_SIDE)?,
                        motion: Motion::Orbit {
                            center: finite2(key("center"), *center)?,
                            radius: positive(key("orbit_radius"), *orbit_radius, MAX_SIDE)?,
                            angular_speed: *angular_speed,
                            phase: phase_deg.to_radians(),
                        },
                    }
                }
            });
        }

        Ok(Scene {
            name: file.name,
            description: file.description,
            world: World::new(arena, shapes, moving, grid),
        })
    }
}

/// "line L, column C" of a byte offset, for TOML errors.
fn locate(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
    format!("line {line}, column {col}")
}
