//! Checkpoints: a run continued from its state at any boundary (settling, the transient, the
//! averaging window, inside a block, with snapshots and trajectories, a large system kept in cell
//! order) gives the output of the run that was not interrupted, to the bit, and so do the step
//! loop's calls of any length; a checkpoint of another packing is refused.

use beltsim_physics::*;

/// Which boundary to stop at.
type Boundary = fn(Stage) -> bool;

fn bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    bincode::serde::encode_to_vec(v, bincode::config::standard()).expect("encode")
}

/// The paper's scene, short: 4 transient cycles, 6 averaged in blocks of 2, 20 samples per
/// cycle, two snapshots and a trajectory frame every 100 steps of the last cycle.
fn short(count: usize, width_d: f64, seed: u64) -> (Model, Protocol) {
    let mut m = Model::paper();
    m.count = count;
    m.width_m = width_d * m.mean_diameter_m;
    let mut p = Protocol::paper(&m);
    p.seed = seed;
    // Settling reports (a checkpoint boundary) every cycle's steps, 2000 steps of 6 dt = 0.15 s.
    p.settle_max_s = 0.3;
    p.transient_cycles = 4;
    p.average_cycles = 6;
    p.block_cycles = 2;
    p.samples_per_cycle = 20;
    p.recording.snapshots = 2;
    p.recording.trajectory_every_steps = Some(100);
    (m, p)
}

/// Run to the boundary where `stop` first holds, go through a serialised checkpoint into a
/// freshly set-up simulation, and finish there. Returns the output, the boundary's stage and the
/// steps the continuation took.
fn continued(
    m: &Model,
    p: &Protocol,
    stop: impl Fn(Stage) -> bool,
    blocks_heard: &mut usize,
) -> (RunOutput, Stage, u64) {
    let mut run = Run::new(Simulation::new(m.clone(), p.clone()).expect("setup"));
    while !stop(run.stage()) {
        assert_ne!(run.stage(), Stage::Done, "the boundary was never reached");
        run.proceed(&mut |_| {}).expect("run");
    }
    let stage = run.stage();
    let encoded = bytes(&run.checkpoint());
    drop(run);
    let (ck, _): (RunCheckpoint, usize) =
        bincode::serde::decode_from_slice(&encoded, bincode::config::standard()).expect("decode");
    assert_eq!(ck.stage(), stage);
    let at = ck.total_steps();
    let fresh = Simulation::new(m.clone(), p.clone()).expect("setup");
    let resumed = Run::resume(fresh, ck).expect("the checkpoint fits");
    let out = resumed
        .finish(&mut |e| {
            if let Event::Block { .. } = e {
                *blocks_heard += 1;
            }
        })
        .expect("run");
    let after = out.steps - at;
    (out, stage, after)
}

#[test]
fn continuation_is_bit_identical_at_every_kind_of_boundary() {
    let (m, p) = short(200, 20.0, 3);
    let whole = Simulation::new(m.clone(), p.clone())
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    let reference = bytes(&whole);
    assert_eq!(whole.blocks.len(), 3);
    assert_eq!(whole.snapshots.len(), 2);
    assert!(whole.trajectory.as_ref().is_some_and(|t| t.x_m.len() == 21));
    let stops: [(&str, Boundary, usize); 5] = [
        (
            "settling",
            |s| matches!(s, Stage::Settling { step } if step > 0),
            3,
        ),
        ("start of shaking", |s| s == Stage::Shaking { cycle: 0 }, 3),
        ("transient", |s| s == Stage::Shaking { cycle: 2 }, 3),
        // Blocks are cycles 4-5, 6-7 and 8-9: at cycle 7 the second one is half done.
        ("inside a block", |s| s == Stage::Shaking { cycle: 7 }, 2),
        (
            "before the last cycle",
            |s| s == Stage::Shaking { cycle: 9 },
            1,
        ),
    ];
    for (what, stop, blocks_after) in stops {
        let mut heard = 0;
        let (out, stage, after) = continued(&m, &p, stop, &mut heard);
        assert!(
            bytes(&out) == reference,
            "{what} ({stage:?}): the output differs"
        );
        assert!(
            after > 0 && after < out.steps,
            "{what}: {after} of {}",
            out.steps
        );
        assert_eq!(
            heard, blocks_after,
            "{what}: blocks completed after the checkpoint"
        );
    }
}

/// The step loop's own calls are boundaries too: a cycle of shaking in one call of `advance`, in
/// calls of a sampling interval (as a run calls it between its samples) and in calls of 1 and
/// 7 steps leaves the same state, to the bit, with the same number of list builds.
#[test]
fn calls_of_the_step_loop_of_any_length_give_the_same_bits() {
    let (m, p) = short(200, 20.0, 4);
    let shaken = |calls: &[u64]| {
        let mut sim = Simulation::new(m.clone(), p.clone()).expect("setup");
        sim.settle(&mut |_| {}).expect("settling");
        sim.start_shaking();
        let cycle = sim.steps_per_cycle();
        let mut done = 0;
        for &k in calls.iter().cycle() {
            let k = k.min(cycle - done);
            sim.advance(k).expect("shaking");
            done += k;
            if done == cycle {
                break;
            }
        }
        (bytes(&sim.state()), sim.list_builds())
    };
    let (whole, builds) = shaken(&[u64::MAX]);
    assert!(builds > 10, "{builds} list builds in a cycle");
    let interval = Simulation::new(m.clone(), p.clone())
        .expect("setup")
        .steps_per_sample();
    for calls in [&[interval][..], &[1], &[7, 1, 13]] {
        assert!(
            shaken(calls) == (whole.clone(), builds),
            "calls of {calls:?} steps"
        );
    }
}

#[test]
fn continuation_is_bit_identical_in_cell_order() {
    // 2500 discs are re-sorted into cell order at list builds: the checkpoint holds the
    // permuted storage and the list of that order.
    let (m, mut p) = short(2500, 250.0, 5);
    p.transient_cycles = 1;
    p.average_cycles = 2;
    p.block_cycles = 1;
    p.recording.trajectory_every_steps = None;
    let whole = Simulation::new(m.clone(), p.clone())
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    let mut heard = 0;
    let (out, _, _) = continued(&m, &p, |s| s == Stage::Shaking { cycle: 2 }, &mut heard);
    assert!(bytes(&out) == bytes(&whole), "the output differs");
}

#[test]
fn a_checkpoint_of_another_packing_is_refused() {
    let (m, p) = short(200, 20.0, 3);
    let mut run = Run::new(Simulation::new(m.clone(), p.clone()).expect("setup"));
    run.proceed(&mut |_| {}).expect("run");
    let ck = run.checkpoint();
    let mut other = p.clone();
    other.seed = 4;
    let why = Run::resume(
        Simulation::new(m.clone(), other).expect("setup"),
        ck.clone(),
    )
    .expect_err("another seed's packing");
    assert!(why.contains("another packing"), "{why}");
    let mut bigger = m.clone();
    bigger.count = 201;
    let why = Run::resume(Simulation::new(bigger, p).expect("setup"), ck)
        .expect_err("another number of discs");
    assert!(why.contains("for 201 discs"), "{why}");
}
