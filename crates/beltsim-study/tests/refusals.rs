//! Study files refused with the file, the key and the reason: a scene key swept by two axes or
//! named twice in a zipped one, an override that is not `key=value`, a timer out of range, a
//! name that is not one folder name, seeds past the largest a scene holds, a scene file given as
//! a study.

use std::path::{Path, PathBuf};

use beltsim_study::Plan;

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper/scenes/default.toml")
}

/// A study file in a folder of its own, of the paper's scene with the axes `axes` (TOML, after
/// the `[study]` table's own keys).
fn study(name: &str, axes: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beltsim-axes-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("study.toml");
    let text = format!(
        "[study]\nname = \"{name}\"\nscene = {:?}\nseeds = 1\n\n{axes}",
        scene().display().to_string()
    );
    std::fs::write(&p, text).expect("write");
    p
}

#[test]
fn a_key_swept_twice_is_refused() {
    let cases = [
        (
            "two-axes",
            "[[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [20.0]\n\n\
             [[axis]]\nkey = \"belt.amplitude_z_d\"\nvalues = [1.0, 2.0]\n\n\
             [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [30.0, 40.0]\n",
            "axis[2].key",
            "`belt.frequency_hz` is also swept by axis[0]",
        ),
        (
            "zipped-and-plain",
            "[[axis]]\nkeys = [\"belt.amplitude_z_d\", \"belt.frequency_hz\"]\n\
             values = [[1.0, 20.0], [2.0, 30.0]]\n\n\
             [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [40.0]\n",
            "axis[1].key",
            "`belt.frequency_hz` is also swept by axis[0]",
        ),
        (
            "zipped-twice",
            "[[axis]]\nkeys = [\"belt.frequency_hz\", \"belt.frequency_hz\"]\n\
             values = [[20.0, 30.0]]\n",
            "axis[0].keys",
            "`belt.frequency_hz` is named twice in this axis",
        ),
    ];
    for (name, axes, key, reason) in cases {
        let p = study(name, axes);
        let e = Plan::load(&p, None).expect_err(name);
        assert_eq!(e.key, key, "{name}: {e}");
        assert!(e.reason.contains(reason), "{name}: {e}");
        assert!(e.file.ends_with("study.toml"), "{name}: {e}");
        let _ = std::fs::remove_dir_all(p.parent().expect("dir"));
    }
    // Two keys each swept once, one of them in a zipped axis: accepted, 2 x 2 points.
    let p = study(
        "distinct",
        "[[axis]]\nkeys = [\"belt.amplitude_z_d\", \"belt.angle_rad\"]\n\
         values = [[1.0, 0.5], [2.0, 0.7]]\n\n\
         [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [20.0, 30.0]\n",
    );
    let plan = Plan::load(&p, None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(plan.points.len(), 4);
    let _ = std::fs::remove_dir_all(p.parent().expect("dir"));
}

#[test]
fn bad_overrides_timers_and_names_are_refused_with_their_keys() {
    let axis = "\n[[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [20.0]\n";
    let cases = [
        (
            "set",
            "set = [\"protocol.seed=3\", \"nonsense\"]\n",
            "study.set[1]",
            "`nonsense`: expected key=value",
        ),
        (
            "profile-set",
            "\n[profile.quick]\nset = [\"bad\"]\n",
            "profile.quick.set[0]",
            "`bad`: expected key=value",
        ),
        (
            "checkpoint",
            "checkpoint_every_s = 1e300\n",
            "study.checkpoint_every_s",
            "got 1e300",
        ),
        (
            "stall",
            "stall_timeout_s = 1e-9\n",
            "study.stall_timeout_s",
            "got 1e-9",
        ),
    ];
    // The name names the output folder: a path, or nothing, is refused.
    for (name, reason) in [
        ("../elsewhere", "must be one folder name, without '/'"),
        ("", "must not be empty"),
    ] {
        let p = study("named", axis);
        let text = std::fs::read_to_string(&p)
            .expect("read")
            .replace("name = \"named\"", &format!("name = {name:?}"));
        std::fs::write(&p, text).expect("write");
        let e = Plan::load(&p, None).expect_err(name);
        assert_eq!(e.key, "study.name", "{name}: {e}");
        assert!(e.reason.contains(reason), "{name}: {e}");
        let _ = std::fs::remove_dir_all(p.parent().expect("dir"));
    }
    for (name, extra, key, reason) in cases {
        // The study's own keys before the axis; a profile's table after them.
        let p = study(name, &format!("{extra}{axis}"));
        let e = Plan::load(&p, Some("quick").filter(|_| name == "profile-set")).expect_err(name);
        assert_eq!(e.key, key, "{name}: {e}");
        assert!(e.reason.contains(reason), "{name}: {e}");
        let _ = std::fs::remove_dir_all(p.parent().expect("dir"));
    }
}

/// A run's seed reaches its scene as a TOML integer, so the study's last seed must be at most
/// 2^63 - 1: `seed_base = 2^63 - 1` with one seed is accepted, with two it is refused.
#[test]
fn seeds_past_the_largest_toml_integer_are_refused() {
    for (seeds, accepted) in [(1, true), (2, false)] {
        let p = study(
            &format!("seed-base-{seeds}"),
            "[[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [20.0]\n",
        );
        let text = std::fs::read_to_string(&p).expect("read").replace(
            "seeds = 1\n",
            &format!("seeds = {seeds}\nseed_base = 9223372036854775807\n"),
        );
        std::fs::write(&p, text).expect("write");
        match Plan::load(&p, None) {
            Ok(plan) => {
                assert!(accepted, "{seeds} seeds accepted");
                assert_eq!(plan.runs[0].seed, i64::MAX as u64);
            }
            Err(e) => {
                assert!(!accepted, "{seeds} seeds: {e}");
                assert_eq!(e.key, "study.seed_base", "{e}");
                assert!(e.reason.contains("9223372036854775808"), "{e}");
            }
        }
        let _ = std::fs::remove_dir_all(p.parent().expect("dir"));
    }
}

#[test]
fn a_scene_given_as_a_study_is_named_as_one() {
    let p = scene();
    let e = Plan::load(&p, None).expect_err("a scene is not a study");
    assert_eq!(e.key, "study", "{e}");
    assert!(
        e.reason.starts_with("this is a scene file, not a study")
            && e.reason.contains("beltsim run-one"),
        "{e}"
    );
    // A file that is neither keeps the parser's own error.
    let dir = std::env::temp_dir().join(format!("beltsim-neither-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let q = dir.join("study.toml");
    std::fs::write(&q, "[studdy]\nname = \"x\"\n").expect("write");
    let e = Plan::load(&q, None).expect_err("neither");
    assert!(e.reason.contains("unknown field `studdy`"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
