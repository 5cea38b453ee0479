//! The CPU reference engine: the seed's model written to be read, one function per pass,
//! each in the same order of operations as its WGSL twin in `shaders/<name>.wgsl`, over the
//! same `layout` structs. It never calls into the GPU path; its value is that it is obvious.

use glam::Vec3;

use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::layout::{Attractor, Params, Particle, Plane, SpringEntry, State};
use crate::plan::{Pass, Plan, Stage};
use crate::scene::{Integrator, Scene};

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

fn force(f: &[f32; 4]) -> Vec3 {
    Vec3::new(f[0], f[1], f[2])
}

fn set_force(f: &mut [f32; 4], v: Vec3) {
    *f = [v.x, v.y, v.z, 0.0];
}

/// F = 0 for every particle.
pub fn clear_forces(forces: &mut [[f32; 4]]) {
    forces.fill([0.0; 4]);
}

/// F += m g.
pub fn accumulate_gravity(params: &Params, particles: &[Particle], forces: &mut [[f32; 4]]) {
    let g = v3(params.gravity);
    for (p, f) in particles.iter().zip(forces) {
        set_force(f, force(f) + p.mass * g);
    }
}

/// F += G M m (S - x) / |S - x|^3, or the Plummer form (|S - x|^2 + eps^2)^(3/2) when
/// softened; nothing within the minimum distance.
pub fn accumulate_attractors(
    attractors: &[Attractor],
    particles: &[Particle],
    forces: &mut [[f32; 4]],
) {
    for (p, f) in particles.iter().zip(forces) {
        let mut total = force(f);
        for a in attractors {
            let r = v3(a.center) - v3(p.position);
            let r2 = r.dot(r);
            if r2 > a.min_distance2 {
                let s2 = r2 + a.softening2;
                let inv = 1.0 / (s2 * s2.sqrt());
                total += (a.gm * p.mass * inv) * r;
            }
        }
        set_force(f, total);
    }
}

/// F += kd (V - v).
pub fn accumulate_drag(params: &Params, particles: &[Particle], forces: &mut [[f32; 4]]) {
    let wind = v3(params.wind);
    for (p, f) in particles.iter().zip(forces) {
        set_force(f, force(f) + params.drag_kd * (wind - v3(p.velocity)));
    }
}

/// Each particle gathers the damped Hooke force of each of its springs,
/// F_i = -(ks (|d| - d0) + kd d'.d/|d|) d/|d| with d = x_i - x_j, d' = v_i - v_j, in CSR order.
/// Seen from j the same formula gives exactly -F_i. A zero-length spring adds nothing.
pub fn accumulate_springs(
    offsets: &[u32],
    entries: &[SpringEntry],
    particles: &[Particle],
    forces: &mut [[f32; 4]],
) {
    for (i, f) in forces.iter_mut().enumerate() {
        let me = &particles[i];
        let mut total = force(f);
        for e in &entries[offsets[i] as usize..offsets[i + 1] as usize] {
            let other = &particles[e.other as usize];
            let d = v3(me.position) - v3(other.position);
            let len = d.dot(d).sqrt();
            if len > 0.0 {
                let dir = d / len;
                let ddot = v3(me.velocity) - v3(other.velocity);
                let magnitude = e.ks * (len - e.rest_length) + e.kd * ddot.dot(dir);
                total -= magnitude * dir;
            }
        }
        set_force(f, total);
    }
}

/// For each plane the particle touches ([`Plane::touches`]: N.x - c within the contact band)
/// and presses into (N.F < 0): Coulomb friction with the seed's one coefficient, then the
/// normal component of F is cancelled. The friction that would stop the tangential motion
/// within one step is F_stop = -(F_t + m v_par / dt), F_t the tangential force. When
/// |F_stop| <= k_f |N.F| it is applied whole (the particle sticks: a box on a slope shallower
/// than its friction angle stays put, and a sliding one stops instead of reversing); otherwise
/// the seed's sliding friction k_f (N.F) v_par/|v_par| acts (against F_t when v_par = 0).
/// The plane pushes back only as far as the particle does not leave it: with an outward normal
/// velocity v_n > 0 the cancelled force is reduced by up to m v_n / dt, so that rounding noise
/// in v_n (which projection onto the plane never removes) is stopped within a step, while a
/// particle leaving faster (a bounce) feels the whole pressing force.
pub fn apply_plane_contact(
    params: &Params,
    planes: &[Plane],
    particles: &[Particle],
    forces: &mut [[f32; 4]],
) {
    for (p, f) in particles.iter().zip(forces) {
        let v = v3(p.velocity);
        let mut total = force(f);
        for plane in planes {
            if plane.touches(p.position) {
                let n = v3(plane.normal);
                let fn_ = n.dot(total);
                if fn_ < 0.0 {
                    let tangential = total - fn_ * n;
                    let v_n = n.dot(v);
                    let v_par = v - v_n * n;
                    let stop = -(tangential + (p.mass / params.dt) * v_par);
                    let limit = plane.friction * -fn_;
                    let stop_len = stop.dot(stop).sqrt();
                    let speed = v_par.dot(v_par).sqrt();
                    if stop_len <= limit {
                        total += stop;
                    } else if speed > 0.0 {
                        total -= (limit / speed) * v_par;
                    } else {
                        total += (limit / stop_len) * stop;
                    }
                    total -= fn_ * n;
                    if v_n > 0.0 {
                        total -= ((p.mass / params.dt) * v_n).min(-fn_) * n;
                    }
                }
            }
        }
        set_force(f, total);
    }
}

/// One integrator stage: a = F/m, then the stage's update of (x, v). Pinned particles
/// (inverse mass 0) are never written.
pub fn integrate(
    stage: Stage,
    params: &Params,
    particles: &mut [Particle],
    forces: &[[f32; 4]],
    base: &mut [State],
    accum: &mut [State],
) {
    let dt = params.dt;
    let half = 0.5 * dt;
    let sixth = dt / 6.0;
    for (i, p) in particles.iter_mut().enumerate() {
        if p.inv_mass == 0.0 {
            continue;
        }
        let x = v3(p.position);
        let v = v3(p.velocity);
        let a = force(&forces[i]) * p.inv_mass;
        let (nx, nv) = match (stage.integrator, stage.index) {
            (Integrator::Euler, _) => (x + dt * v, v + dt * a),
            (Integrator::SymplecticEuler, _) => {
                let nv = v + dt * a;
                (x + dt * nv, nv)
            }
            (Integrator::Midpoint, 0) => {
                base[i] = state(x, v);
                (x + half * v, v + half * a)
            }
            (Integrator::Midpoint, _) => {
                (v3(base[i].position) + dt * v, v3(base[i].velocity) + dt * a)
            }
            (Integrator::Rk4, 0) => {
                base[i] = state(x, v);
                accum[i] = state(v, a);
                (x + half * v, v + half * a)
            }
            (Integrator::Rk4, 1 | 2) => {
                let acc = &mut accum[i];
                *acc = state(v3(acc.position) + 2.0 * v, v3(acc.velocity) + 2.0 * a);
                let h = if stage.index == 1 { half } else { dt };
                (v3(base[i].position) + h * v, v3(base[i].velocity) + h * a)
            }
            (Integrator::Rk4, _) => (
                v3(base[i].position) + sixth * (v3(accum[i].position) + v),
                v3(base[i].velocity) + sixth * (v3(accum[i].velocity) + a),
            ),
        };
        p.position = nx.to_array();
        p.velocity = nv.to_array();
    }
}

fn state(x: Vec3, v: Vec3) -> State {
    State {
        position: x.to_array(),
        pad0: 0.0,
        velocity: v.to_array(),
        pad1: 0.0,
    }
}

/// For each plane a particle touches ([`Plane::touches`]): if it moves inward (N.v < 0)
/// reflect the normal velocity, v += -(1 + r)(N.v)N, or zero it when slower than the plane's
/// rest speed (`Scene::rest_speed`); then put it back on the plane (x -= (N.x - c) N).
pub fn resolve_plane_collisions(params: &Params, planes: &[Plane], particles: &mut [Particle]) {
    for p in particles.iter_mut() {
        if p.inv_mass == 0.0 {
            continue;
        }
        let mut x = v3(p.position);
        let mut v = v3(p.velocity);
        for plane in planes {
            if plane.touches(x.to_array()) {
                let n = v3(plane.normal);
                let vn = n.dot(v);
                if vn < 0.0 {
                    let rest = params.rest_speed / (1.0 - plane.restitution.min(0.95));
                    if -vn < rest {
                        v -= vn * n;
                    } else {
                        v -= (1.0 + plane.restitution) * vn * n;
                    }
                }
                x -= plane.depth(x.to_array()) * n;
            }
        }
        p.position = x.to_array();
        p.velocity = v.to_array();
    }
}

/// True for NaN and +-infinity, by the exponent bits (as the shader tests them).
pub fn is_non_finite(x: f32) -> bool {
    x.to_bits() & 0x7f80_0000 == 0x7f80_0000
}

/// The lowest id whose position or velocity is not finite.
pub fn check_finite(particles: &[Particle]) -> Option<u32> {
    particles
        .iter()
        .position(|p| {
            p.position
                .iter()
                .chain(&p.velocity)
                .any(|c| is_non_finite(*c))
        })
        .map(|i| i as u32)
}

/// The reference engine: the scene's data in `layout` form and a cursor in time.
pub struct CpuEngine {
    plan: Plan,
    params: Params,
    attractors: Vec<Attractor>,
    planes: Vec<Plane>,
    spring_offsets: Vec<u32>,
    spring_entries: Vec<SpringEntry>,
    particles: Vec<Particle>,
    forces: Vec<[f32; 4]>,
    base: Vec<State>,
    accum: Vec<State>,
    step: u64,
}

impl CpuEngine {
    pub fn new(scene: &Scene) -> CpuEngine {
        let n = scene.particle_count();
        let (spring_offsets, spring_entries) = scene.spring_csr();
        CpuEngine {
            plan: Plan::for_scene(scene),
            params: scene.params(),
            attractors: scene.layout_attractors(),
            planes: scene.layout_planes(),
            spring_offsets,
            spring_entries,
            particles: scene.initial_particles(),
            forces: vec![[0.0; 4]; n],
            base: vec![State::default(); n],
            accum: vec![State::default(); n],
            step: 0,
        }
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The particles as they are now (no copy).
    pub fn state(&self) -> &[Particle] {
        &self.particles
    }

    /// The force buffer as the last pass left it.
    pub fn forces(&self) -> &[[f32; 4]] {
        &self.forces
    }

    /// Runs one pass on the current buffers.
    pub fn run_pass(&mut self, pass: Pass) {
        match pass {
            Pass::ClearForces => clear_forces(&mut self.forces),
            Pass::AccumulateGravity => {
                accumulate_gravity(&self.params, &self.particles, &mut self.forces)
            }
            Pass::AccumulateAttractors => {
                accumulate_attractors(&self.attractors, &self.particles, &mut self.forces)
            }
            Pass::AccumulateDrag => {
                accumulate_drag(&self.params, &self.particles, &mut self.forces)
            }
            Pass::AccumulateSprings => accumulate_springs(
                &self.spring_offsets,
                &self.spring_entries,
                &self.particles,
                &mut self.forces,
            ),
            Pass::ApplyPlaneContact => apply_plane_contact(
                &self.params,
                &self.planes,
                &self.particles,
                &mut self.forces,
            ),
            Pass::Integrate(stage) => integrate(
                stage,
                &self.params,
                &mut self.particles,
                &self.forces,
                &mut self.base,
                &mut self.accum,
            ),
            Pass::ResolvePlaneCollisions => {
                resolve_plane_collisions(&self.params, &self.planes, &mut self.particles)
            }
            // The step loop checks after every step; as a lone pass it changes nothing.
            Pass::CheckFinite => {}
        }
    }

    /// Overwrites the force buffer (for single-pass parity tests).
    pub fn set_forces(&mut self, forces: &[[f32; 4]]) {
        self.forces.copy_from_slice(forces);
    }

    /// Overwrites the integrator scratch (for single-pass parity tests).
    pub fn set_scratch(&mut self, base: &[State], accum: &[State]) {
        self.base.copy_from_slice(base);
        self.accum.copy_from_slice(accum);
    }

    pub fn scratch(&self) -> (&[State], &[State]) {
        (&self.base, &self.accum)
    }
}

impl Engine for CpuEngine {
    fn backend(&self) -> String {
        "cpu".to_string()
    }

    fn step(&mut self, steps: u64) -> Result<()> {
        for _ in 0..steps {
            for i in 0..self.plan.passes.len() {
                let pass = self.plan.passes[i];
                self.run_pass(pass);
            }
            self.step += 1;
            if let Some(id) = check_finite(&self.particles) {
                let p = self.particles[id as usize];
                return Err(Error::NonFinite {
                    step: self.step,
                    particle: id,
                    position: p.position,
                    velocity: p.velocity,
                });
            }
        }
        Ok(())
    }

    fn particles(&mut self) -> Result<Vec<Particle>> {
        Ok(self.particles.clone())
    }

    fn set_particles(&mut self, particles: &[Particle]) -> Result<()> {
        self.particles.copy_from_slice(particles);
        Ok(())
    }

    fn steps_done(&self) -> u64 {
        self.step
    }
}
