//! Every figure of the paper has a study in `configs/paper/`: it expands and passes the checks
//! of every point, its full profile runs at least the paper's lengths (45 transient and 45
//! averaged cycles) with at least 8 seeds, and its `quick` profile is short. The other shipped
//! studies (`configs/*.toml`) expand too.

use std::path::{Path, PathBuf};

use beltsim_scene::Scene;
use beltsim_study::Plan;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cycles(plan: &Plan) -> (u64, u64) {
    let p = &plan.points[0];
    let s = Scene::load(&plan.scene_file, &p.overrides)
        .expect("scene")
        .scene;
    let (_, protocol) = s.to_kernel();
    (protocol.transient_cycles, protocol.average_cycles)
}

#[test]
fn every_figure_has_a_full_and_a_quick_study() {
    for fig in [
        "fig1a",
        "fig1b",
        "fig1b-friction",
        "fig1c",
        "fig2a",
        "fig2b",
        "fig2c",
        "fig3",
        "fig4",
        "fig5",
        "fig6",
        "fig7",
        "choices",
        "low-friction",
    ] {
        let path = root().join("configs/paper").join(format!("{fig}.toml"));
        let full = Plan::load(&path, None).unwrap_or_else(|e| panic!("{e}"));
        let quick = Plan::load(&path, Some("quick")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(full.name, fig);
        assert!(full.seeds >= 8, "{fig}: {} seeds", full.seeds);
        let (t, a) = cycles(&full);
        assert!(t >= 45 && a >= 45, "{fig}: {t} + {a} cycles");
        let (t, a) = cycles(&quick);
        assert!(
            t + a <= 10 && quick.seeds <= 2,
            "{fig} quick: {t} + {a} cycles"
        );
        assert_eq!(full.points.len(), quick.points.len());
    }
}

#[test]
fn figure_3_draws_three_panels() {
    let plan = Plan::load(&root().join("configs/paper/fig3.toml"), None).expect("fig3");
    let mut panels: Vec<_> = plan.points.iter().filter_map(|p| p.panel.clone()).collect();
    panels.dedup();
    assert_eq!(panels, ["a", "b", "c"]);
}

#[test]
fn the_other_shipped_studies_expand() {
    // The quickstart: 8 frequencies x 4 seeds; the adaptive example: 2 frequencies, up to 16
    // seeds each, planned in full.
    for (file, points, runs, target) in [
        ("quickstart.toml", 8, 32, false),
        ("adaptive.toml", 2, 32, true),
    ] {
        let plan = Plan::load(&root().join("configs").join(file), None).expect(file);
        assert_eq!(plan.points.len(), points, "{file}");
        assert_eq!(plan.runs.len(), runs, "{file}");
        assert_eq!(plan.target.is_some(), target, "{file}");
    }
}
