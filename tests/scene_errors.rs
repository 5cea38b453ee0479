//! One test per kind of bad scene input: each parses TOML text, checks the `Error` variant
//! and its key (or line and column), and checks that the message a user sees names the key,
//! the offending value and what is allowed.

use glam::Vec3;
use motes::scene::{ParticleInit, Plane, Spring};
use motes::{Error, Scene};

/// A valid scene with two particles (ids 0 and 1); tests append the bad part.
const BASE: &str = "\
[simulation]
dt = 0.01

[[particles]]
positions = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
mass = 1.0
";

fn with(extra: &str) -> String {
    format!("{BASE}\n{extra}")
}

/// Parses `text`, which must fail.
fn parse_err(text: &str) -> Error {
    match motes::scene::file::parse(text, "bad.toml") {
        Ok(_) => panic!("scene should be rejected:\n{text}"),
        Err(e) => e,
    }
}

/// Parses `text`, which must fail with `Error::Invalid` at `key` with `value`; checks that the
/// message names the key, the value and `allowed`, and returns the message.
fn assert_invalid(text: &str, key: &str, value: &str, allowed: &str) -> String {
    let e = parse_err(text);
    let message = e.to_string();
    match &e {
        Error::Invalid {
            key: k,
            value: v,
            allowed: a,
        } => {
            assert_eq!(k, key, "key of {message:?}");
            assert_eq!(v, value, "value of {message:?}");
            assert!(a.contains(allowed), "allowed of {message:?}");
        }
        other => panic!("expected Error::Invalid for `{key}`, got {other:?}"),
    }
    assert!(message.contains(&format!("`{key}`")), "{message}");
    assert!(message.contains(&format!("= {value}")), "{message}");
    assert!(message.contains(allowed), "{message}");
    message
}

/// Parses `text`, which must fail with `Error::Syntax` at `line`:`column`; checks that the
/// message starts with `bad.toml:LINE:COLUMN:` and returns it.
fn assert_syntax(text: &str, line: usize, column: usize) -> String {
    let e = parse_err(text);
    let message = e.to_string();
    match &e {
        Error::Syntax {
            path,
            line: l,
            column: c,
            ..
        } => {
            assert_eq!(path, "bad.toml");
            assert_eq!((*l, *c), (line, column), "position of {message:?}");
        }
        other => panic!("expected Error::Syntax at {line}:{column}, got {other:?}"),
    }
    let prefix = format!("bad.toml:{line}:{column}: ");
    assert!(message.starts_with(&prefix), "{message}");
    message
}

#[test]
fn base_scene_is_valid() {
    let scene = motes::scene::file::parse(BASE, "bad.toml").expect("BASE is a valid scene");
    assert_eq!(scene.particle_count(), 2);
}

#[test]
fn toml_syntax_error_names_line_and_column() {
    // Line 4, `dt = = 0.01`: the second `=` is the 6th character.
    let text = "# A scene with a typo on line 4.\n[simulation]\nsteps = 10\ndt = = 0.01\n";
    let message = assert_syntax(text, 4, 6);
    assert!(message.contains('='), "{message}");
}

#[test]
fn unclosed_table_header_names_line_and_column() {
    // Line 4 is `[[particles]`: 12 characters, the missing `]` would be the 13th.
    let text =
        "[simulation]\ndt = 0.01\n\n[[particles]\npositions = [[0.0, 0.0, 0.0]]\nmass = 1.0\n";
    let message = assert_syntax(text, 4, 13);
    assert!(message.contains(']'), "{message}");
}

#[test]
fn syntax_error_column_counts_characters_not_bytes() {
    // Line 3 is `"é" = = 1`: `é` is two bytes but one character; the second `=` is the 7th.
    let text = "[simulation]\ndt = 0.01\n\"é\" = = 1\n";
    assert_syntax(text, 3, 7);
}

#[test]
fn unknown_key_is_named_with_its_position() {
    // Line 11 of BASE + the plane table is `restitutoin = 0.5`.
    let text =
        with("[[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nrestitutoin = 0.5\n");
    let message = assert_syntax(&text, 11, 1);
    assert!(message.contains("`restitutoin`"), "{message}");
    assert!(message.contains("unknown field"), "{message}");
    // The keys that are allowed there, so the typo is easy to fix.
    assert!(message.contains("`restitution`"), "{message}");
    assert!(message.contains("`friction`"), "{message}");
}

#[test]
fn unknown_section_is_named() {
    let text = with("[gravty]\ng = [0.0, -9.81, 0.0]\n");
    let message = assert_syntax(&text, 8, 2);
    assert!(message.contains("`gravty`"), "{message}");
    assert!(message.contains("`gravity`"), "{message}");
}

#[test]
fn zero_mass_is_rejected() {
    let text =
        "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 0.0\n";
    assert_invalid(text, "particles[0].mass", "0", "must be > 0");
}

#[test]
fn negative_mass_is_rejected() {
    let text =
        "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = -2.5\n";
    assert_invalid(text, "particles[0].mass", "-2.5", "must be > 0");
}

#[test]
fn mass_in_a_later_group_names_that_group() {
    let text = with("[[particles]]\npositions = [[0.0, 2.0, 0.0]]\nmass = -1\n");
    assert_invalid(&text, "particles[1].mass", "-1", "must be > 0");
}

#[test]
fn zero_entry_in_a_mass_list_names_its_index() {
    let text = "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]\nmass = [1.0, 0.0]\n";
    assert_invalid(text, "particles[0].mass[1]", "0", "must be > 0");
}

#[test]
fn mass_list_of_the_wrong_length_is_rejected() {
    let text = "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]\nmass = [1.0, 2.0, 3.0]\n";
    let message = assert_invalid(
        text,
        "particles[0].mass",
        "3 entries",
        "one number or one per particle (2)",
    );
    assert!(message.contains("(2)"), "{message}");
}

#[test]
fn mass_of_the_wrong_type_says_what_is_expected() {
    // Line 5 is `mass = "heavy"`; the value starts at character 8.
    let text =
        "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = \"heavy\"\n";
    let message = assert_syntax(text, 5, 8);
    assert!(message.contains("`mass`"), "{message}");
    assert!(message.contains("one number per particle"), "{message}");
    assert!(
        !message.contains("untagged"),
        "internal serde wording: {message}"
    );
}

#[test]
fn zero_dt_is_rejected() {
    let text = "[simulation]\ndt = 0.0\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    assert_invalid(text, "simulation.dt", "0", "must be > 0");
}

#[test]
fn negative_dt_is_rejected() {
    let text =
        "[simulation]\ndt = -0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    assert_invalid(text, "simulation.dt", "-0.01", "must be > 0");
}

#[test]
fn restitution_above_one_is_rejected() {
    let text =
        with("[[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nrestitution = 1.5\n");
    assert_invalid(&text, "planes[0].restitution", "1.5", "must be in [0, 1]");
}

#[test]
fn negative_restitution_is_rejected() {
    let text =
        with("[[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nrestitution = -0.1\n");
    assert_invalid(&text, "planes[0].restitution", "-0.1", "must be in [0, 1]");
}

#[test]
fn restitution_in_a_second_plane_names_that_plane() {
    let text = with(
        "[[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nrestitution = 1.0\n\n\
         [[planes]]\npoint = [3.0, 0.0, 0.0]\nnormal = [-1.0, 0.0, 0.0]\nrestitution = 2\n",
    );
    assert_invalid(&text, "planes[1].restitution", "2", "must be in [0, 1]");
}

#[test]
fn negative_friction_is_rejected() {
    let text =
        with("[[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nfriction = -0.2\n");
    assert_invalid(&text, "planes[0].friction", "-0.2", "must be >= 0");
}

#[test]
fn zero_plane_normal_is_rejected() {
    let text = with("[[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 0.0]\n");
    assert_invalid(
        &text,
        "planes[0].normal",
        "[0.0, 0.0, 0.0]",
        "must be a non-zero vector",
    );
}

#[test]
fn nan_position_is_rejected() {
    let text = "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0], [0.0, nan, 0.0]]\nmass = 1.0\n";
    assert_invalid(
        text,
        "particles[0].positions[1]",
        "[0.0, NaN, 0.0]",
        "every component must be a finite number",
    );
}

#[test]
fn infinite_gravity_is_rejected() {
    let text = with("[gravity]\ng = [0.0, -inf, 0.0]\n");
    assert_invalid(
        &text,
        "gravity.g",
        "[0.0, -inf, 0.0]",
        "every component must be a finite number",
    );
}

#[test]
fn nan_gravity_is_rejected() {
    let text = with("[gravity]\ng = [nan, 0.0, 0.0]\n");
    assert_invalid(
        &text,
        "gravity.g",
        "[NaN, 0.0, 0.0]",
        "every component must be a finite number",
    );
}

#[test]
fn infinite_velocity_is_rejected() {
    let text = "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\nvelocity = [inf, 0.0, 0.0]\n";
    assert_invalid(
        text,
        "particles[0].velocity",
        "[inf, 0.0, 0.0]",
        "every component must be a finite number",
    );
}

#[test]
fn nan_dt_is_rejected() {
    let text = "[simulation]\ndt = nan\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    assert_invalid(text, "simulation.dt", "NaN", "must be a finite number");
}

#[test]
fn spring_to_a_missing_particle_is_rejected() {
    let text = with("[[springs]]\npairs = [[0, 1], [1, 5]]\nks = 10.0\nkd = 0.1\n");
    let message = assert_invalid(
        &text,
        "springs[0].pairs[1]",
        "[1, 5]",
        "particle id 5 does not exist",
    );
    assert!(message.contains("0..=1"), "the valid ids: {message}");
}

#[test]
fn spring_to_a_negative_particle_id_is_rejected() {
    let text = with("[[springs]]\npairs = [[-1, 1]]\nks = 10.0\nkd = 0.1\n");
    assert_invalid(
        &text,
        "springs[0].pairs[0]",
        "[-1, 1]",
        "particle id -1 does not exist",
    );
}

#[test]
fn spring_from_a_particle_to_itself_is_rejected() {
    let text = with("[[springs]]\npairs = [[1, 1]]\nks = 10.0\nkd = 0.1\n");
    assert_invalid(
        &text,
        "springs[0].pairs[0]",
        "[1, 1]",
        "a spring needs two different particles",
    );
}

#[test]
fn empty_positions_group_is_rejected() {
    let text = "[simulation]\ndt = 0.01\n[[particles]]\npositions = []\nmass = 1.0\n";
    assert_invalid(
        text,
        "particles[0].positions",
        "[]",
        "a group needs at least one particle",
    );
}

#[test]
fn box_of_zero_particles_is_rejected() {
    let text = "[simulation]\ndt = 0.01\n[[particles]]\nbox = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0], count = 0 }\nmass = 1.0\n";
    assert_invalid(text, "particles[0].box.count", "0", "must be in 1..=");
}

#[test]
fn scene_without_particles_is_rejected() {
    assert_invalid(
        "[simulation]\ndt = 0.01\n",
        "particles",
        "(none)",
        "at least one [[particles]] group",
    );
}

const GRID_4X3: &str = "\
[simulation]
dt = 0.01

[[particles]]
grid = { origin = [0.0, 0.0, 0.0], u = [1.0, 0.0, 0.0], v = [0.0, 0.0, 1.0], nu = 4, nv = 3 }
mass = 1.0
";

#[test]
fn lattice_pin_outside_the_lattice_is_rejected() {
    let text = format!("{GRID_4X3}pinned = [[0, 0], [4, 0]]\n");
    assert_invalid(
        &text,
        "particles[0].pinned[1]",
        "[4, 0]",
        "lattice pins must lie in [0, 3] x [0, 2]",
    );
}

#[test]
fn lattice_pin_with_a_negative_coordinate_is_rejected() {
    let text = format!("{GRID_4X3}pinned = [[3, 2], [1, -1]]\n");
    assert_invalid(
        &text,
        "particles[0].pinned[1]",
        "[1, -1]",
        "lattice pins must lie in [0, 3] x [0, 2]",
    );
}

#[test]
fn index_pin_outside_the_group_is_rejected() {
    let text = with("pinned = [0, 2]\n");
    // `pinned` is appended after a blank line, still inside the [[particles]] table.
    assert_invalid(
        &text,
        "particles[0].pinned[1]",
        "2",
        "must be an index within the group, 0..=1",
    );
}

#[test]
fn missing_simulation_section_is_rejected() {
    let text = "[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    let message = assert_syntax(text, 1, 1);
    assert!(message.contains("missing field `simulation`"), "{message}");
}

#[test]
fn missing_dt_is_rejected() {
    // The position is that of the [simulation] table, on line 3.
    let text =
        "# no dt\n\n[simulation]\nsteps = 10\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    let message = assert_syntax(text, 3, 1);
    assert!(message.contains("missing field `dt`"), "{message}");
}

#[test]
fn unknown_integrator_is_rejected() {
    // Line 3 is `integrator = "leapfrog"`; the value starts at character 14.
    let text = "[simulation]\ndt = 0.01\nintegrator = \"leapfrog\"\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    let message = assert_syntax(text, 3, 14);
    assert!(message.contains("`leapfrog`"), "{message}");
    for name in [
        "euler",
        "symplectic_euler",
        "midpoint",
        "rk4",
        "verlet",
        "rk45",
    ] {
        assert!(message.contains(&format!("`{name}`")), "{message}");
    }
}

#[test]
fn negative_steps_are_rejected() {
    let text = "[simulation]\ndt = 0.01\nsteps = -5\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    assert_invalid(text, "simulation.steps", "-5", "must be >= 0");
}

#[test]
fn negative_spring_constant_is_rejected() {
    let text = with("[[springs]]\npairs = [[0, 1]]\nks = -10.0\nkd = 0.1\n");
    assert_invalid(&text, "springs[0].ks", "-10", "must be >= 0");
}

/// Checks the builder's error is `Error::Invalid` at `key` and that its message names it.
fn assert_builder_invalid(result: motes::Result<Scene>, key: &str, value: &str, allowed: &str) {
    let e = result.expect_err("builder should reject the scene");
    let message = e.to_string();
    match &e {
        Error::Invalid {
            key: k, value: v, ..
        } => {
            assert_eq!(k, key, "{message}");
            assert_eq!(v, value, "{message}");
        }
        other => panic!("expected Error::Invalid for `{key}`, got {other:?}"),
    }
    assert!(message.contains(&format!("`{key}`")), "{message}");
    assert!(message.contains(value), "{message}");
    assert!(message.contains(allowed), "{message}");
}

#[test]
fn builder_rejects_bad_values_naming_their_key() {
    let particle = ParticleInit::new(Vec3::new(0.0, 1.0, 0.0), 1.0);
    let ground = Plane::new(Vec3::ZERO, Vec3::Y);

    assert_builder_invalid(
        Scene::builder()
            .particle(particle)
            .plane(ground.with_restitution(2.0))
            .build(),
        "planes[0].restitution",
        "2",
        "must be in [0, 1]",
    );
    assert_builder_invalid(
        Scene::builder().dt(0.0).particle(particle).build(),
        "simulation.dt",
        "0",
        "must be > 0",
    );
    assert_builder_invalid(
        Scene::builder()
            .particle(particle)
            .particle(ParticleInit::new(Vec3::ZERO, -1.0))
            .build(),
        "particle 1 mass",
        "-1",
        "must be > 0",
    );
    assert_builder_invalid(
        Scene::builder()
            .particle(particle)
            .particle(particle)
            .spring(Spring::new(0, 2, 1.0, 0.0))
            .build(),
        "springs[0] particle id",
        "2",
        "must name an existing particle, 0..=1",
    );
    assert_builder_invalid(
        Scene::builder()
            .particle(particle)
            .plane(Plane::new(Vec3::ZERO, Vec3::ZERO))
            .build(),
        "planes[0].normal",
        "[0.0, 0.0, 0.0]",
        "must be a non-zero vector",
    );
    // A good builder scene still builds.
    let scene = Scene::builder()
        .particle(particle)
        .plane(ground.with_restitution(1.0).with_friction(0.0))
        .build()
        .expect("valid scene");
    assert_eq!(scene.planes[0].restitution, 1.0);
}

#[test]
fn velocity_spread_outside_a_box_group_or_negative_is_rejected() {
    let explicit = "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 0.0, 0.0]]\nmass = 1.0\nvelocity_spread = [1.0, 1.0, 1.0]\n";
    let e = motes::scene::file::parse(explicit, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`particles[0].velocity_spread`")
            && e.contains("only a `box` or `grid` group draws random velocities"),
        "{e}"
    );
    // A grid draws them: each component within velocity +- spread, and not all equal.
    let grid = "[simulation]\ndt = 0.01\n[[particles]]\ngrid = { origin = [0.0, 0.0, 0.0], u = [1.0, 0.0, 0.0], v = [0.0, 0.0, 1.0], nu = 3, nv = 3 }\nmass = 1.0\nvelocity = [2.0, 0.0, 0.0]\nvelocity_spread = [0.5, 0.25, 0.0]\n";
    let scene = motes::scene::file::parse(grid, "grid.toml").expect("a grid with a spread");
    let v: Vec<glam::Vec3> = scene.particles.iter().map(|p| p.velocity).collect();
    assert!(v
        .iter()
        .all(|v| (v.x - 2.0).abs() <= 0.5 && v.y.abs() <= 0.25 && v.z == 0.0));
    assert!(v.windows(2).any(|w| w[0] != w[1]), "{v:?}");
    let negative = "[simulation]\ndt = 0.01\n[[particles]]\nbox = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0], count = 3 }\nmass = 1.0\nvelocity_spread = [1.0, -1.0, 1.0]\n";
    let e = motes::scene::file::parse(negative, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`particles[0].velocity_spread`") && e.contains(">= 0"),
        "{e}"
    );
}

#[test]
fn velocity_spread_draws_velocities_within_the_spread_from_the_seed() {
    let text = "[simulation]\ndt = 0.01\nseed = 3\n[[particles]]\nbox = { min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0], count = 500 }\nmass = 1.0\nvelocity = [0.0, 5.0, 0.0]\nvelocity_spread = [1.0, 0.5, 0.0]\n";
    let a = motes::scene::file::parse(text, "s.toml").unwrap();
    let b = motes::scene::file::parse(text, "s.toml").unwrap();
    assert_eq!(a, b, "same seed, same particles");
    let vs: Vec<glam::Vec3> = a.particles.iter().map(|p| p.velocity).collect();
    assert!(vs
        .iter()
        .all(|v| v.x.abs() <= 1.0 && (v.y - 5.0).abs() <= 0.5 && v.z == 0.0));
    let mean_x = vs.iter().map(|v| v.x).sum::<f32>() / vs.len() as f32;
    assert!(mean_x.abs() < 0.1, "centred on `velocity`: mean {mean_x}");
    assert!(
        vs.iter().any(|v| v.x > 0.8) && vs.iter().any(|v| v.x < -0.8),
        "spans the spread"
    );
}

#[test]
fn contact_and_tolerance_are_checked() {
    let base = "[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = 1.0\n";
    let text = format!("[simulation]\ndt = 0.01\ncontact = \"sometimes\"\n{base}");
    let message = assert_syntax(&text, 3, 11);
    for name in ["after_step", "impact_time"] {
        assert!(message.contains(&format!("`{name}`")), "{message}");
    }
    let text = format!(
        "[simulation]\ndt = 0.01\nintegrator = \"rk45\"\ntolerance = {{ rtol = 0.0 }}\n{base}"
    );
    assert_invalid(&text, "simulation.tolerance.rtol", "0", "must be > 0");
    let text = format!(
        "[simulation]\ndt = 0.01\nintegrator = \"rk45\"\ntolerance = {{ rtol = 1e-6, btol = 1.0 }}\n{base}"
    );
    let message = parse_err(&text).to_string();
    assert!(message.contains("btol"), "{message}");
    let text = format!("[simulation]\ndt = 0.01\nintegrator = \"rk45\"\nsubsteps = 4\n{base}");
    assert_invalid(&text, "simulation.substeps", "4", "rk45");
}

/// `[interaction]`: each bad value names its key, value and range; a key of the other kind
/// and an unknown kind are errors, never ignored.
mod interaction {
    use super::*;
    use motes::scene::{Interaction, InteractionLaw};

    fn interaction(body: &str) -> String {
        with(&format!("[interaction]\n{body}\n"))
    }

    #[test]
    fn both_kinds_parse_with_their_defaults() {
        let soft = motes::scene::file::parse(
            &interaction("kind = \"soft_sphere\"\nrange = 0.05\nstiffness = 2000.0"),
            "ok.toml",
        )
        .unwrap();
        assert_eq!(
            soft.interaction,
            Some(Interaction::soft_sphere(0.05, 2000.0, 0.0))
        );
        let sph = motes::scene::file::parse(
            &interaction(
                "kind = \"sph\"\nrange = 0.1\nstiffness = 50.0\nviscosity = 0.2\nnegative_pressure = true",
            ),
            "ok.toml",
        )
        .unwrap();
        assert_eq!(
            sph.interaction.unwrap().law,
            InteractionLaw::Sph {
                rest_density: 1000.0,
                stiffness: 50.0,
                viscosity: 0.2,
                negative_pressure: true
            }
        );
        let none = motes::scene::file::parse(BASE, "ok.toml").unwrap();
        assert_eq!(none.interaction, None);
    }

    #[test]
    fn range_must_be_positive() {
        for v in ["0.0", "-0.05"] {
            let text = interaction(&format!(
                "kind = \"soft_sphere\"\nrange = {v}\nstiffness = 1.0"
            ));
            assert_invalid(
                &text,
                "interaction.range",
                &format!("{}", v.parse::<f32>().unwrap()),
                "> 0",
            );
        }
    }

    #[test]
    fn soft_sphere_values() {
        let text = interaction("kind = \"soft_sphere\"\nrange = 0.05\nstiffness = 0.0");
        assert_invalid(&text, "interaction.stiffness", "0", "> 0");
        let text =
            interaction("kind = \"soft_sphere\"\nrange = 0.05\nstiffness = 10.0\ndamping = -0.5");
        assert_invalid(&text, "interaction.damping", "-0.5", ">= 0");
        let text = interaction("kind = \"soft_sphere\"\nrange = 0.05");
        assert_invalid(&text, "interaction.stiffness", "(missing)", "required");
    }

    #[test]
    fn sph_values() {
        let text =
            interaction("kind = \"sph\"\nrange = 0.05\nstiffness = 10.0\nrest_density = 0.0");
        assert_invalid(&text, "interaction.rest_density", "0", "> 0");
        let text = interaction("kind = \"sph\"\nrange = 0.05\nstiffness = -1.0");
        assert_invalid(&text, "interaction.stiffness", "-1", "> 0");
        let text = interaction("kind = \"sph\"\nrange = 0.05\nstiffness = 1.0\nviscosity = -0.1");
        assert_invalid(&text, "interaction.viscosity", "-0.1", ">= 0");
    }

    #[test]
    fn keys_of_the_other_kind_are_named() {
        let text = interaction(
            "kind = \"soft_sphere\"\nrange = 0.05\nstiffness = 10.0\nrest_density = 1000.0",
        );
        let m = assert_invalid(&text, "interaction.rest_density", "(given)", "soft_sphere");
        assert!(m.contains("range, stiffness and damping"), "{m}");
        let text =
            interaction("kind = \"soft_sphere\"\nrange = 0.05\nstiffness = 10.0\nviscosity = 0.1");
        assert_invalid(&text, "interaction.viscosity", "(given)", "soft_sphere");
        let text = interaction("kind = \"sph\"\nrange = 0.05\nstiffness = 10.0\ndamping = 0.1");
        assert_invalid(&text, "interaction.damping", "(given)", "\"sph\"");
    }

    #[test]
    fn unknown_kind_is_named() {
        let text = interaction("kind = \"lennard_jones\"\nrange = 0.05\nstiffness = 1.0");
        assert_invalid(
            &text,
            "interaction.kind",
            "\"lennard_jones\"",
            "\"soft_sphere\", \"sph\" or \"wcsph\"",
        );
    }

    #[test]
    fn builder_validates_too() {
        let scene = Scene::builder()
            .particle(ParticleInit::new(Vec3::ZERO, 1.0))
            .interaction(Interaction::sph(0.1, 1000.0, 0.0, 0.0))
            .build();
        assert!(matches!(scene, Err(Error::Invalid { key, .. }) if key == "interaction.stiffness"));
    }
}

/// `[simulation] preconditioner` names its three values, and parses each.
#[test]
fn preconditioner_names_its_values() {
    let text = BASE.replace("dt = 0.01", "dt = 0.01\npreconditioner = \"ilu\"");
    assert_invalid(
        &text,
        "simulation.preconditioner",
        "\"ilu\"",
        "\"auto\", \"multigrid\" or \"block_jacobi\"",
    );
    for p in motes::scene::Preconditioner::ALL {
        let text = BASE.replace(
            "dt = 0.01",
            &format!("dt = 0.01\npreconditioner = \"{}\"", p.name()),
        );
        let scene = motes::scene::file::parse(&text, "ok.toml").unwrap();
        assert_eq!(scene.solver.preconditioner, p);
    }
    let default = motes::scene::file::parse(BASE, "ok.toml").unwrap();
    assert_eq!(
        default.solver.preconditioner,
        motes::scene::Preconditioner::Auto
    );
}
