//! ROS `map_server` maps: a `map.yaml` description plus a PGM image (P2 ASCII or P5
//! binary) become an [`OccupancyGrid`].
//!
//! The YAML keys are those of `map_server`: `image` (path relative to the YAML
//! file), `resolution` (m/cell), `origin: [x, y, yaw]` (the lower-left pixel's pose),
//! `occupied_thresh`, `free_thresh`, `negate` (0/1 or true/false) and `mode`
//! (`trinary`, the default, or `scale`). As in `map_server`, a pixel of value `v`
//! with maximum `maxval` has occupancy probability `p = (maxval − v) / maxval`
//! (`p = v / maxval` when negated); `p > occupied_thresh` is occupied,
//! `p < free_thresh` is free and anything between is unknown. In `scale` mode the
//! in-between cells carry a graded occupancy in ROS; the simulator treats every
//! non-free cell as blocking, so both modes give the same world. `raw` mode is
//! rejected with an error.
//!
//! `map.yaml` files are flat `key: value` documents, so this module reads that YAML
//! subset itself (scalars, quoted strings, `[a, b, c]` lists, `#` comments) instead
//! of pulling in a YAML library; anything outside it is an error naming the line.

use super::geometry::Vec2;
use super::grid::{Cell, OccupancyGrid};
use crate::error::SimError;
use std::path::{Path, PathBuf};

/// The parsed `map.yaml`.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    pub image: PathBuf,
    pub resolution: f64,
    pub origin: [f64; 3],
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub negate: bool,
    pub mode: MapMode,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapMode {
    Trinary,
    Scale,
}

/// A greyscale PGM image: `pixels[row·width + col]`, row 0 at the *top* (as stored).
#[derive(Debug, Clone, PartialEq)]
pub struct Pgm {
    pub width: usize,
    pub height: usize,
    pub maxval: u32,
    pub pixels: Vec<u16>,
}

/// Loads `map.yaml` and the image it names into a grid.
pub fn load_ros_map(yaml_path: &Path) -> Result<OccupancyGrid, SimError> {
    let text = std::fs::read_to_string(yaml_path)
        .map_err(|source| SimError::Io { path: yaml_path.to_path_buf(), source })?;
    let meta = parse_map_yaml(&text, yaml_path)?;
    let image_path = match yaml_path.parent() {
        Some(dir) if meta.image.is_relative() => dir.join(&meta.image),
        _ => meta.image.clone(),
    };
    let bytes =
        std::fs::read(&image_path).map_err(|source| SimError::Io { path: image_path.clone(), source })?;
    let pgm = parse_pgm(&bytes, &image_path)?;
    Ok(grid_from_pgm(&meta, &pgm))
}

/// Converts image pixels to cells with the `map_server` threshold rule.
pub fn grid_from_pgm(meta: &MapYaml, pgm: &Pgm) -> OccupancyGrid {
    let maxval = pgm.maxval as f64;
    let mut cells = Vec::with_capacity(pgm.width * pgm.height);
    // Grid row 0 is the bottom image row.
    for row in (0..pgm.height).rev() {
        for col in 0..pgm.width {
            let v = pgm.pixels[row * pgm.width + col] as f64;
            let p = if meta.negate { v / maxval } else { (maxval - v) / maxval };
            cells.push(if p > meta.occupied_thresh {
                Cell::Occupied
            } else if p < meta.free_thresh {
                Cell::Free
            } else {
                Cell::Unknown
            });
        }
    }
    OccupancyGrid::new(
        pgm.width,
        pgm.height,
        meta.resolution,
        Vec2::new(meta.origin[0], meta.origin[1]),
        meta.origin[2],
        cells,
    )
}

/// Parses the `map.yaml` subset described in the module docs.
pub fn parse_map_yaml(text: &str, path: &Path) -> Result<MapYaml, SimError> {
    let err = |key: &str, msg: String| SimError::format(path, key, msg);
    let (mut image, mut resolution, mut origin) = (None, None, None);
    let (mut occ, mut free, mut negate, mut mode) = (None, None, false, MapMode::Trinary);
    for (n, raw) in text.lines().enumerate() {
        let line = strip_comment(raw).trim();
        if line.is_empty() || line == "---" {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(err(&format!("line {}", n + 1), format!("expected `key: value`, found `{line}`")));
        };
        let (key, value) = (key.trim(), unquote(value.trim()));
        let number = |allowed: &str| -> Result<f64, SimError> {
            value
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(key, format!("value `{value}` is not a number; allowed: {allowed}")))
        };
        match key {
            "image" => {
                if value.is_empty() {
                    return Err(err(key, "empty image path".into()));
                }
                image = Some(PathBuf::from(value))
            }
            "resolution" => {
                let r = number("a number > 0 (metres per cell)")?;
                if r <= 0.0 {
                    return Err(err(key, format!("value {r} out of range; allowed: > 0 (metres per cell)")));
                }
                resolution = Some(r);
            }
            "origin" => {
                let inner = value.strip_prefix('[').and_then(|v| v.strip_suffix(']')).ok_or_else(|| {
                    err(key, format!("value `{value}` is not a list; allowed: [x, y, yaw]"))
                })?;
                let parts: Vec<_> = inner.split(',').map(|s| s.trim().parse::<f64>()).collect();
                match parts.as_slice() {
                    [Ok(x), Ok(y), Ok(yaw)] if x.is_finite() && y.is_finite() && yaw.is_finite() => {
                        origin = Some([*x, *y, *yaw])
                    }
                    _ => {
                        return Err(err(
                            key,
                            format!("value `{value}` invalid; allowed: [x, y, yaw], 3 numbers"),
                        ));
                    }
                }
            }
            "occupied_thresh" => occ = Some(number("a number in [0, 1]")?),
            "free_thresh" => free = Some(number("a number in [0, 1]")?),
            "negate" => {
                negate = match value {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    _ => {
                        return Err(err(key, format!("value `{value}` invalid; allowed: 0, 1, true, false")));
                    }
                }
            }
            "mode" => {
                mode = match value {
                    "trinary" => MapMode::Trinary,
                    "scale" => MapMode::Scale,
                    _ => {
                        return Err(err(
                            key,
                            format!("value `{value}` not supported; allowed: trinary, scale"),
                        ));
                    }
                }
            }
            _ => {
                return Err(err(
                    key,
                    "unknown key; allowed: image, resolution, origin, occupied_thresh, free_thresh, negate, mode"
                        .into(),
                ));
            }
        }
    }
    let missing = |k: &str| err(k, "missing required key".into());
    let occupied_thresh = occ.ok_or_else(|| missing("occupied_thresh"))?;
    let free_thresh = free.ok_or_else(|| missing("free_thresh"))?;
    if !(0.0..=1.0).contains(&occupied_thresh) {
        return Err(err("occupied_thresh", format!("value {occupied_thresh} out of range; allowed: [0, 1]")));
    }
    if !(0.0..=1.0).contains(&free_thresh) || free_thresh > occupied_thresh {
        return Err(err(
            "free_thresh",
            format!("value {free_thresh} out of range; allowed: [0, occupied_thresh = {occupied_thresh}]"),
        ));
    }
    Ok(MapYaml {
        image: image.ok_or_else(|| missing("image"))?,
        resolution: resolution.ok_or_else(|| missing("resolution"))?,
        origin: origin.ok_or_else(|| missing("origin"))?,
        occupied_thresh,
        free_thresh,
        negate,
        mode,
    })
}

fn strip_comment(line: &str) -> &str {
    // A `#` starts a comment unless it is inside quotes.
    let mut quote = None;
    for (i, ch) in line.char_indices() {
        match (ch, quote) {
            ('"' | '\'', None) => quote = Some(ch),
            (c, Some(q)) if c == q => quote = None,
            ('#', None) => return &line[..i],
            _ => {}
        }
    }
    line
}

fn unquote(v: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = v.strip_prefix(q).and_then(|s| s.strip_suffix(q)) {
            return inner;
        }
    }
    v
}

/// Largest map accepted (pixels): 10,000 × 10,000 cells, a 500 m square at 5 cm.
pub const MAX_PIXELS: usize = 100_000_000;

/// Parses a PGM image, P2 (ASCII) or P5 (binary, 1 or 2 bytes per pixel).
pub fn parse_pgm(bytes: &[u8], path: &Path) -> Result<Pgm, SimError> {
    let err = |key: &str, msg: String| SimError::format(path, key, msg);
    let mut pos = 0usize;
    let magic = next_token(bytes, &mut pos).ok_or_else(|| err("magic", "empty file".into()))?;
    let binary = match magic {
        b"P2" => false,
        b"P5" => true,
        other => {
            return Err(err(
                "magic",
                format!("`{}` is not a greyscale PGM; allowed: P2, P5", String::from_utf8_lossy(other)),
            ));
        }
    };
    let mut header = |key: &str, max: u64| -> Result<u64, SimError> {
        let tok = next_token(bytes, &mut pos).ok_or_else(|| err(key, "missing (file truncated)".into()))?;
        let s = String::from_utf8_lossy(tok);
        match s.parse::<u64>() {
            Ok(v) if v >= 1 && v <= max => Ok(v),
            _ => Err(err(key, format!("value `{s}` invalid; allowed: integer in [1, {max}]"))),
        }
    };
    let width = header("width", 1 << 16)? as usize;
    let height = header("height", 1 << 16)? as usize;
    let maxval = header("maxval", 65535)? as u32;
    let n = width * height;
    if n > MAX_PIXELS {
        return Err(err(
            "width",
            format!("{width}×{height} image too large; allowed: at most {MAX_PIXELS} pixels"),
        ));
    }
    // Never reserve more than the file could hold (a lying header must not
    // allocate gigabytes).
    let mut pixels = Vec::with_capacity(n.min(bytes.len()));
    if binary {
        // Exactly one whitespace byte separates the header from the raster.
        pos += 1;
        let bpp = if maxval < 256 { 1 } else { 2 };
        let raster = bytes.get(pos..).unwrap_or(&[]);
        if raster.len() < n * bpp {
            return Err(err(
                "pixels",
                format!("raster has {} bytes; a {width}×{height} image needs {}", raster.len(), n * bpp),
            ));
        }
        for k in 0..n {
            let v = if bpp == 1 {
                raster[k] as u16
            } else {
                u16::from_be_bytes([raster[2 * k], raster[2 * k + 1]])
            };
            pixels.push(v);
        }
    } else {
        for k in 0..n {
            let tok = next_token(bytes, &mut pos).ok_or_else(|| {
                err("pixels", format!("found {k} pixels; a {width}×{height} image needs {n}"))
            })?;
            let s = String::from_utf8_lossy(tok);
            pixels.push(match s.parse::<u32>() {
                Ok(v) if v <= maxval => v as u16,
                _ => {
                    return Err(err(
                        &format!("pixel {k}"),
                        format!("value `{s}` invalid; allowed: [0, {maxval}]"),
                    ));
                }
            });
        }
    }
    for v in &mut pixels {
        if *v as u32 > maxval {
            return Err(err("pixels", format!("value {v} exceeds maxval {maxval}")));
        }
    }
    Ok(Pgm { width, height, maxval, pixels })
}

/// The next whitespace-separated header token, skipping `#` comments.
fn next_token<'a>(bytes: &'a [u8], pos: &mut usize) -> Option<&'a [u8]> {
    loop {
        while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        if *pos < bytes.len() && bytes[*pos] == b'#' {
            while *pos < bytes.len() && bytes[*pos] != b'\n' {
                *pos += 1;
            }
            continue;
        }
        break;
    }
    if *pos >= bytes.len() {
        return None;
    }
    let start = *pos;
    while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() {
        *pos += 1;
    }
    Some(&bytes[start..*pos])
}

/// Encodes a P5 image (used to write test fixtures and by tools).
pub fn encode_p5(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    let mut out = format!("P5\n# written by roam-sim\n{width} {height}\n255\n").into_bytes();
    out.extend_from_slice(pixels);
    out
}
