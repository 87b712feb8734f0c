//! Names inside a run directory: run names (`runs/<name>`), role names
//! (`logs/<role>.log`) and the default run name, the UTC start time.

use crate::error::RunDirError;
use std::time::{SystemTime, UNIX_EPOCH};

/// Letters, digits, `-`, `_` and `.`, not empty and not starting with `.` (so a
/// name never climbs out of its folder or hides itself).
pub(crate) fn validate_name(what: &'static str, name: &str) -> Result<(), RunDirError> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok { Ok(()) } else { Err(RunDirError::BadName { what, name: name.to_owned() }) }
}

/// `YYYYmmdd-HHMMSS` in UTC.
pub fn default_run_name(now: SystemTime) -> String {
    let secs = now.duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian (H. Hinnant's
/// `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + (m <= 2) as i64;
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn timestamp_names() {
        assert_eq!(default_run_name(UNIX_EPOCH), "19700101-000000");
        // 2026-12-12 13:05:01 UTC = 1797080701 s.
        assert_eq!(default_run_name(UNIX_EPOCH + Duration::from_secs(1_797_080_701)), "20261212-130501");
        // Leap day.
        assert_eq!(default_run_name(UNIX_EPOCH + Duration::from_secs(951_782_400)), "20000229-000000");
    }

    #[test]
    fn names_that_stay_in_their_folder() {
        for good in ["exp-1", "a.b_c", "learner"] {
            validate_name("run name", good).unwrap();
        }
        for bad in ["", "../x", ".hidden", "a/b", "a b"] {
            assert!(validate_name("run name", bad).is_err(), "{bad:?}");
        }
    }
}
