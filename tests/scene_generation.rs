//! What scene files generate: the splitmix64 stream behind `box` groups, pinned to the
//! reference implementation and to fixed particles (docs/scene-format.md: "the same seed gives the same
//! particles in every version"), and the spring counts of `grid` lattices.

use motes::scene::file::{parse, SplitMix64};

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
