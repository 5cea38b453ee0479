//! `wcsph` held against water: the Martin and Moyce (1952) dam break and a hydrostatic tank,
//! as scenes at a chosen resolution, with what a run is measured by (the front, the pressure
//! along a vertical line, the total energy). `tests/fluid.rs` runs them at what CI can afford;
//! `examples/validation/dam_break.rs` at a finer lattice for the committed figure.

use glam::Vec3;

use crate::error::Result;
use crate::layout::{InteractionParams, Particle};
use crate::scene::{Integrator, Interaction, ParticleInit, Plane, Scene, SceneBuilder, Wcsph};

/// Gravity, m/s^2.
pub const G: f32 = 9.81;

/// Martin and Moyce (1952), n^2 = 2 (column height 2a): the front Z = x / a against
/// T = t sqrt(2 g / a), as Ocellaris' `scripts/plot_dam_break.py` lists it (DualSPHysics' and
/// PySPH's copies agree within 2-3 %).
pub const MARTIN_MOYCE: [(f32, f32); 15] = [
    (0.41, 1.11),
    (0.84, 1.22),
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.51, 3.00),
    (2.65, 3.22),
    (2.83, 3.44),
    (2.98, 3.67),
    (3.11, 3.89),
    (3.33, 4.11),
];

/// A column of water `a` wide and `2 a` tall against the wall x = 0 on the floor y = 0, in a
/// slab `layers` spacings thick between the walls z = 0 and z = layers spacing (free-slip,
/// as the experiment's narrow tank is taken in 2-D), `across` particles across `a`.
#[derive(Clone, Copy, Debug)]
pub struct DamBreak {
    /// a, metres.
    pub a: f32,
    /// Particles across a (the lattice spacing is a / across).
    pub across: u32,
    /// The slab's thickness in spacings.
    pub layers: u32,
    /// The kernel's support over the spacing (3: smoothing length 1.5 spacings).
    pub support: f32,
    pub integrator: Integrator,
    /// The floor's friction: > 0 makes it a no-slip wall for the fluid.
    pub floor_friction: f32,
    /// The fluid's constants (c0 is set from the column, [`DamBreak::sound_speed`]).
    pub water: Wcsph,
}

impl DamBreak {
    /// The dam break at `across` particles across a = 0.1 m, 4 layers thick.
    pub fn new(across: u32) -> DamBreak {
        DamBreak {
            a: 0.1,
            across,
            layers: 4,
            support: 3.0,
            integrator: Integrator::SymplecticEuler,
            floor_friction: 0.5,
            water: Wcsph::water(0.0),
        }
    }

    pub fn spacing(&self) -> f32 {
        self.a / self.across as f32
    }

    /// c0 = 10 sqrt(2 g H), H = 2 a: ten times the speed of a fall from the column's top.
    pub fn sound_speed(&self) -> f32 {
        10.0 * (2.0 * G * 2.0 * self.a).sqrt()
    }

    /// The acoustic step the advisor gives (`scene::stability`): 0.2 h / c0 with h = range / 2.
    pub fn dt(&self) -> f32 {
        crate::scene::stability::wcsph_dt(self.support * self.spacing(), self.sound_speed(), 1e-6)
    }

    /// t of T = t sqrt(2 g / a).
    pub fn time_of(&self, big_t: f32) -> f64 {
        big_t as f64 * (self.a as f64 / (2.0 * G as f64)).sqrt()
    }

    /// The scene, `steps` long enough to pass T = `until`.
    pub fn scene(&self, until: f32) -> Result<Scene> {
        let s = self.spacing();
        let rho0 = 1000.0;
        let mut b = SceneBuilder::default()
            .dt(self.dt())
            .integrator(self.integrator)
            .gravity(Vec3::new(0.0, -G, 0.0))
            .interaction(Interaction::wcsph(
                self.support * s,
                Wcsph {
                    sound_speed: self.sound_speed(),
                    ..self.water
                },
            ));
        b = b.steps((self.time_of(until) / self.dt() as f64).ceil() as u64);
        let thickness = self.layers as f32 * s;
        // The floor no-slip (friction > 0), the back wall and the slab's faces free-slip.
        for (point, normal, friction) in [
            (Vec3::ZERO, Vec3::Y, self.floor_friction),
            (Vec3::ZERO, Vec3::X, 0.0),
            (Vec3::ZERO, Vec3::Z, 0.0),
            (Vec3::new(0.0, 0.0, thickness), -Vec3::Z, 0.0),
        ] {
            b = b.plane(
                Plane::new(point, normal)
                    .with_restitution(0.0)
                    .with_friction(friction),
            );
        }
        let m = rho0 * s * s * s;
        for j in 0..2 * self.across {
            for k in 0..self.layers {
                for i in 0..self.across {
                    let x = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * s;
                    b = b.particle(ParticleInit::new(x, m));
                }
            }
        }
        b.build()
    }

    /// The front Z = x / a: the farthest particle's centre plus half a spacing (the cell of
    /// water it stands for), over a.
    pub fn front(&self, particles: &[Particle]) -> f32 {
        let x = particles
            .iter()
            .map(|p| p.position[0])
            .fold(f32::MIN, f32::max);
        (x + 0.5 * self.spacing()) / self.a
    }
}

/// A tank of still water `depth` deep on the floor y = 0, `width` x `width` wide between
/// four walls, `spacing` apart, starting at rest in hydrostatic balance.
#[derive(Clone, Copy, Debug)]
pub struct Tank {
    pub depth: f32,
    pub width: f32,
    pub spacing: f32,
    pub support: f32,
    pub integrator: Integrator,
}

impl Tank {
    pub fn sound_speed(&self) -> f32 {
        10.0 * (2.0 * G * self.depth).sqrt()
    }

    pub fn dt(&self) -> f32 {
        crate::scene::stability::wcsph_dt(self.support * self.spacing, self.sound_speed(), 1e-6)
    }

    /// The scene, `seconds` long.
    pub fn scene(&self, seconds: f32) -> Result<Scene> {
        let s = self.spacing;
        let n = (self.width / s).round() as u32;
        let layers = (self.depth / s).round() as u32;
        let mut b = SceneBuilder::default()
            .dt(self.dt())
            .integrator(self.integrator)
            .steps((seconds / self.dt()).ceil() as u64)
            .gravity(Vec3::new(0.0, -G, 0.0))
            .interaction(Interaction::wcsph(
                self.support * s,
                Wcsph::water(self.sound_speed()),
            ));
        let w = n as f32 * s;
        for (point, normal) in [
            (Vec3::ZERO, Vec3::Y),
            (Vec3::ZERO, Vec3::X),
            (Vec3::new(w, 0.0, 0.0), -Vec3::X),
            (Vec3::ZERO, Vec3::Z),
            (Vec3::new(0.0, 0.0, w), -Vec3::Z),
        ] {
            b = b.plane(Plane::new(point, normal).with_restitution(0.0));
        }
        let m = 1000.0 * s * s * s;
        for j in 0..layers {
            for k in 0..n {
                for i in 0..n {
                    let x = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * s;
                    b = b.particle(ParticleInit::new(x, m));
                }
            }
        }
        b.build()
    }
}

/// Total energy: kinetic, gravitational (-m g . x) and the Tait internal energy
/// m e(rho), e = (B / rho0) ((r^6 - 1) / 6 + 1 / r - 1) with r = rho / rho0 (the work of
/// compression, p / rho^2 integrated over rho), summed in f64.
pub fn energy(
    ip: &InteractionParams,
    gravity: [f32; 3],
    particles: &[Particle],
    density: &[[f32; 2]],
) -> f64 {
    let b = ip.tait_b as f64;
    let rho0 = ip.rest_density as f64;
    particles
        .iter()
        .zip(density)
        .map(|(p, d)| {
            let m = p.mass as f64;
            let v2: f64 = p.velocity.iter().map(|&v| (v as f64) * (v as f64)).sum();
            let gx: f64 = (0..3)
                .map(|k| gravity[k] as f64 * p.position[k] as f64)
                .sum();
            let r = d[0] as f64 / rho0;
            let e = b / rho0 * ((r.powi(6) - 1.0) / 6.0 + 1.0 / r - 1.0);
            0.5 * m * v2 - m * gx + m * e
        })
        .sum()
}

/// A sampled state: T, the particles, their densities and pressures.
pub type Frame = (f32, Vec<Particle>, Vec<[f32; 2]>);

/// Runs `engine` (built from `dam.scene(..)`) from its start through the times of `table`
/// (T, Z pairs such as [`MARTIN_MOYCE`]'s, in order): the front Z at the step nearest each,
/// and the state at the step nearest each of `frames` (times of T, in order) on the way.
pub fn fronts(
    engine: &mut dyn crate::Engine,
    dam: &DamBreak,
    table: &[(f32, f32)],
    frames: &[f32],
) -> Result<(Vec<f32>, Vec<Frame>)> {
    let dt = dam.dt() as f64;
    let mut done = 0u64;
    let mut times: Vec<(f32, bool)> = table.iter().map(|&(t, _)| (t, true)).collect();
    times.extend(frames.iter().map(|&t| (t, false)));
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut out, mut states) = (Vec::new(), Vec::new());
    for (t, front) in times {
        let at = (dam.time_of(t) / dt).round() as u64;
        engine.step(at - done)?;
        done = at;
        let particles = engine.particles()?;
        if front {
            out.push(dam.front(&particles));
        } else {
            let fluid = engine.fluid()?.unwrap_or_default();
            states.push((t, particles, fluid));
        }
    }
    Ok((out, states))
}
