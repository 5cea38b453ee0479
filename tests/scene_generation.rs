//! What scene files generate: the splitmix64 stream behind `box` groups, pinned to the
//! reference implementation and to fixed particles (docs/scene-format.md: "the same seed gives the same
//! particles in every version"), and the spring counts of `grid` lattices; and the
//! resampling behind `motes bench --particles` (`parse_resampled`): counts, extents,
//! spacings, pins and the errors for what it cannot resample.

use motes::scene::file::{parse, parse_resampled, Resample, SplitMix64};

/// The first outputs of Vigna's reference `splitmix64.c` for the seed 1477776061723855037
/// (as published with rand_xoshiro's port of it).
#[test]
fn splitmix64_is_the_reference_generator() {
    let mut rng = SplitMix64(1_477_776_061_723_855_037);
    let expected = [
        1_985_237_415_132_408_290u64,
        2_979_275_885_539_914_483,
        13_511_426_838_097_143_398,
        8_488_337_342_461_049_707,
        15_141_737_807_933_549_159,
    ];
    for e in expected {
        assert_eq!(rng.next_u64(), e);
    }
}

const BOX: &str = r#"
[simulation]
dt = 0.001
seed = 7
[[particles]]
positions = [[0.0, 0.0, 0.0]]
mass = 1.0
[[particles]]
box = { min = [-1.0, 0.0, 2.0], max = [1.0, 4.0, 2.5], count = 3 }
mass = 1.0
velocity = [0.5, 0.0, 0.0]
velocity_spread = [0.25, 0.0, 1.0]
"#;

/// A `box` group's particles follow the documented mapping from the stream (group 1 of seed 7),
/// and stay the values they were when the format was frozen.
#[test]
fn box_groups_are_the_documented_draws_and_stay_fixed() {
    let scene = parse(BOX, "box.toml").unwrap();
    let mut rng = SplitMix64(7 ^ 1u64.wrapping_mul(0xD1B5_4A32_D192_ED03));
    let (lo, hi) = ([-1.0f32, 0.0, 2.0], [1.0f32, 4.0, 2.5]);
    let mut draw = |lo: [f32; 3], hi: [f32; 3]| {
        [0, 1, 2].map(|k| {
            let u = rng.next_f32();
            lo[k] + (hi[k] - lo[k]) * u
        })
    };
    let positions: Vec<[f32; 3]> = (0..3).map(|_| draw(lo, hi)).collect();
    let velocities: Vec<[f32; 3]> = (0..3)
        .map(|_| {
            let u = draw([0.0; 3], [1.0; 3]);
            let (v, s) = ([0.5f32, 0.0, 0.0], [0.25f32, 0.0, 1.0]);
            [0, 1, 2].map(|k| v[k] + s[k] * (2.0 * u[k] - 1.0))
        })
        .collect();
    for i in 0..3 {
        assert_eq!(scene.particles[1 + i].position.to_array(), positions[i]);
        assert_eq!(scene.particles[1 + i].velocity.to_array(), velocities[i]);
    }
    // Frozen: these are the particles seed 7 gave when the format was fixed; a change here
    // changes every scene file that uses a box.
    assert_eq!(scene.particles[1].position.to_array(), FROZEN_FIRST);
}

const FROZEN_FIRST: [f32; 3] = [-0.24631512, 3.2675385, 2.1341004];

/// A grid lattice of nu x nv particles has nv (nu - 1) + nu (nv - 1) structural springs,
/// 2 (nu - 1)(nv - 1) shear and nv (nu - 2) + nu (nv - 2) bend springs: the example cloth
/// (32 x 32, all three) has 5,826.
#[test]
fn lattice_spring_counts() {
    let count = |nu: usize, nv: usize, structural: bool, shear: bool, bend: bool| {
        let text = format!(
            "[simulation]\ndt = 0.001\n[[particles]]\ngrid = {{ origin = [0.0, 0.0, 0.0], u = [0.1, 0.0, 0.0], v = [0.0, 0.0, 0.1], nu = {nu}, nv = {nv} }}\nmass = 1.0\nsprings = {{ ks = 1.0, kd = 0.0, structural = {structural}, shear = {shear}, bend = {bend} }}\n"
        );
        parse(&text, "grid.toml").unwrap().springs.len()
    };
    for (nu, nv) in [(2usize, 2usize), (3, 5), (7, 4), (32, 32)] {
        let structural = nv * (nu - 1) + nu * (nv - 1);
        let shear = 2 * (nu - 1) * (nv - 1);
        let bend = nv * nu.saturating_sub(2) + nu * nv.saturating_sub(2);
        assert_eq!(
            count(nu, nv, true, false, false),
            structural,
            "{nu} x {nv} structural"
        );
        assert_eq!(
            count(nu, nv, false, true, false),
            shear,
            "{nu} x {nv} shear"
        );
        assert_eq!(count(nu, nv, false, false, true), bend, "{nu} x {nv} bend");
        assert_eq!(count(nu, nv, true, true, true), structural + shear + bend);
    }
    let cloth = motes::scene::file::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/scenes/cloth.toml"
    )))
    .unwrap();
    assert_eq!((cloth.particle_count(), cloth.springs.len()), (1024, 5826));
}

const RESAMPLED: &str = r#"
[simulation]
dt = 0.001

[[particles]]
positions = [[0.0, 5.0, 0.0], [1.0, 5.0, 0.0]]
mass = 2.0

[[particles]]
box = { min = [-1.0, 0.0, -2.0], max = [1.0, 4.0, 2.0], count = 1000 }
mass = 0.5

[[particles]]
grid = { origin = [0.0, 3.0, 0.0], u = [0.1, 0.0, 0.0], v = [0.0, 0.0, 0.1], nu = 10, nv = 20 }
mass = 0.01
springs = { ks = 100.0, kd = 0.1 }
pinned = [[0, 0], [9, 0], [9, 19]]
"#;

/// The box and grid groups share the target less the fixed `positions` group in proportion
/// to their counts (1000 : 200): at 4x, the box gets 4000 particles and the grid's sides
/// double (20 x 40, about the same 800). At the same extent the box keeps its corners and the
/// grid its span (spacings 9/19 and 19/39 of the old); at the same spacing the box grows
/// about its centre by 4^(1/3) a side and the grid keeps its step. The lattice pins stay at
/// the same corners, every particle keeps its group's mass and the springs their constant.
#[test]
fn resampling_keeps_extent_or_spacing_pins_and_masses() {
    let base = parse(RESAMPLED, "t").unwrap();
    assert_eq!(base.particle_count(), 2 + 1000 + 200);
    let target = 2 + 4 * 1200;
    for how in [Resample::Extent, Resample::Density] {
        let s = parse_resampled(RESAMPLED, "t", target as u64, how).unwrap();
        assert_eq!(s.particle_count(), 2 + 4000 + 20 * 40, "{how:?}");
        let x = |i: usize| s.particles[i].position;
        assert_eq!(
            (x(0), x(1)),
            (base.particles[0].position, base.particles[1].position)
        );
        assert!(s.particles[..2].iter().all(|p| p.mass == 2.0));
        assert!(s.particles[2..4002].iter().all(|p| p.mass == 0.5));
        assert!(s.particles[4002..].iter().all(|p| p.mass == 0.01));
        let (lo, hi) =
            s.particles[2..4002]
                .iter()
                .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
                    (
                        [0, 1, 2].map(|k| lo[k].min(p.position[k])),
                        [0, 1, 2].map(|k| hi[k].max(p.position[k])),
                    )
                });
        let half = match how {
            Resample::Extent => [1.0f32, 2.0, 2.0],
            Resample::Density => [1.0, 2.0, 2.0].map(|h: f32| h * 4f32.cbrt()),
        };
        let centre = [0.0, 2.0, 0.0];
        for k in 0..3 {
            // 4000 uniform draws come within 1% of each face.
            assert!(
                lo[k] >= centre[k] - half[k] && lo[k] < centre[k] - 0.98 * half[k],
                "{how:?} lo {lo:?}"
            );
            assert!(
                hi[k] <= centre[k] + half[k] && hi[k] > centre[k] + 0.98 * half[k],
                "{how:?} hi {hi:?}"
            );
        }
        let grid = |i: usize, j: usize| s.particles[4002 + j * 20 + i].position;
        let (du, dv) = match how {
            Resample::Extent => (0.1 * 9.0 / 19.0, 0.1 * 19.0 / 39.0),
            Resample::Density => (0.1, 0.1),
        };
        assert!(
            (grid(1, 0)[0] - du).abs() < 1e-6,
            "{how:?}: {:?}",
            grid(1, 0)
        );
        assert!(
            (grid(0, 1)[2] - dv).abs() < 1e-6,
            "{how:?}: {:?}",
            grid(0, 1)
        );
        if how == Resample::Extent {
            assert!((grid(19, 39)[0] - 0.9).abs() < 1e-5 && (grid(19, 39)[2] - 1.9).abs() < 1e-5);
        }
        let pinned: Vec<(usize, usize)> = (0..40)
            .flat_map(|j| (0..20).map(move |i| (i, j)))
            .filter(|&(i, j)| s.particles[4002 + j * 20 + i].pinned)
            .collect();
        assert_eq!(pinned, [(0, 0), (19, 0), (19, 39)], "{how:?}");
        assert!(s.springs.iter().all(|sp| sp.ks == 100.0));
        // Structural springs of a 20 x 40 lattice.
        assert_eq!(s.springs.len(), 19 * 40 + 20 * 39);
    }
    // Down to a tenth: the box keeps at least one particle, a grid side at least two.
    let s = parse_resampled(RESAMPLED, "t", 122, Resample::Extent).unwrap();
    assert_eq!(s.particle_count(), 2 + 100 + 3 * 6);
}

/// What resampling cannot do: an error naming the key or `--particles`, the value and why.
#[test]
fn resampling_errors_name_what_it_cannot_resample() {
    let springs = format!("{RESAMPLED}\n[[springs]]\npairs = [[0, 1]]\nks = 1.0\nkd = 0.0\n");
    let masses = RESAMPLED.replace(
        "count = 1000 }\nmass = 0.5",
        "count = 3 }\nmass = [0.5, 0.5, 0.5]",
    );
    let only_positions =
        "[simulation]\ndt = 0.001\n\n[[particles]]\npositions = [[0.0, 0.0, 0.0]]\nmass = 1.0\n";
    for (text, target, expect) in [
        (springs.as_str(), 5000, "`springs` = 1 [[springs]] tables: --particles cannot resample a scene with explicit spring pairs"),
        (masses.as_str(), 5000, "`particles[1].mass` = (list): --particles resamples a box or grid group with one mass"),
        (only_positions, 10, "`--particles` = 10: the scene has no `box` or `grid` group to resample"),
        (RESAMPLED, 2, "`--particles` = 2: must exceed the 2 particles of the scene's `positions` groups"),
    ] {
        let err = parse_resampled(text, "t", target, Resample::Extent).unwrap_err().to_string();
        assert!(err.contains(expect), "{err}");
    }
}
