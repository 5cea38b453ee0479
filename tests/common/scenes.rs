//! Scenes that several test binaries build: random clouds, boxes and tanks of planes, an sph
//! column, and the example scenes.
#![allow(dead_code)]

use glam::Vec3;
use motes::scene::file::SplitMix64;
use motes::scene::{Integrator, Interaction, ParticleInit, Plane};
use motes::Scene;

/// `n` particles at random in the cube [0, side]^3, at random velocities of up to `speed` / 2
/// per component, of 10 to 20 g.
pub fn cloud(n: usize, side: f32, speed: f32, seed: u64) -> Vec<ParticleInit> {
    let mut rng = SplitMix64(seed);
    (0..n)
        .map(|_| {
            let x = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * side;
            let v = (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5) * speed;
            ParticleInit::new(x, 0.01 + 0.01 * rng.next_f32()).with_velocity(v)
        })
        .collect()
}

/// A closed box [0, 0.4] x [0, inf) x [0, 0.4] of planes, restitution 0.3.
pub fn boxed(b: motes::SceneBuilder) -> motes::SceneBuilder {
    let walls = [
        (Vec3::ZERO, Vec3::Y),
        (Vec3::ZERO, Vec3::X),
        (Vec3::new(0.4, 0.0, 0.0), -Vec3::X),
        (Vec3::ZERO, Vec3::Z),
        (Vec3::new(0.0, 0.0, 0.4), -Vec3::Z),
    ];
    walls.into_iter().fold(b, |b, (point, normal)| {
        let mut p = Plane::new(point, normal);
        p.restitution = 0.3;
        p.friction = 0.3;
        b.plane(p)
    })
}

/// Planes around [0, wx] x [0, inf) x [0, wz], restitution 0, no friction.
pub fn tank(b: motes::SceneBuilder, wx: f32, wz: f32) -> motes::SceneBuilder {
    let walls = [
        (Vec3::ZERO, Vec3::Y),
        (Vec3::ZERO, Vec3::X),
        (Vec3::new(wx, 0.0, 0.0), -Vec3::X),
        (Vec3::ZERO, Vec3::Z),
        (Vec3::new(0.0, 0.0, wz), -Vec3::Z),
    ];
    walls.into_iter().fold(b, |b, (point, normal)| {
        let mut p = Plane::new(point, normal);
        p.restitution = 0.0;
        p.friction = 0.0;
        b.plane(p)
    })
}

/// An sph column of nx x ny x nz particles at spacing s from (s/2, s/2, s/2), h = 2 s, the
/// mass that gives a lattice its rest density, in a tank of wx x wz.
pub fn sph_column(nx: usize, ny: usize, nz: usize, wx: f32, wz: f32) -> Scene {
    let s = 0.01f32;
    let mut b = tank(
        Scene::builder()
            .dt(1e-4)
            .integrator(Integrator::SymplecticEuler)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .interaction(Interaction::sph(2.0 * s, 1000.0, 400.0, 10.0)),
        wx,
        wz,
    );
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let x = (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s;
                b = b.particle(ParticleInit::new(x, 1000.0 * s * s * s));
            }
        }
    }
    b.build().unwrap()
}

/// The example scenes without `[interaction]` (`examples/scenes/`), by path, sorted.
pub fn example_scenes() -> Vec<(String, Scene)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/scenes");
    let mut out: Vec<(String, Scene)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| {
            (
                p.display().to_string(),
                motes::scene::file::load(&p).unwrap(),
            )
        })
        // The [interaction] scenes (granular, dam_break) have their lockstep windows in
        // tests/interaction.rs: a late window here is reached by running the CPU engine
        // through half the scene, tens of thousands of particles for thousands of steps.
        .filter(|(_, scene)| scene.interaction.is_none())
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(out.len() >= 4, "the example scenes are there");
    out
}
