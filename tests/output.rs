//! `motes run --out`: the files other programs read, read back by those programs, not by
//! motes' own code: NumPy's `numpy.load` (`.npy`, `.npz`), VTK's own XML reader, the one
//! ParaView uses (`.vtp`, and each frame of a `.pvd` collection, whose XML Python's standard
//! library parses), and meshio (`.ply`), with the values compared bit for bit against the
//! engine's state. Then the temporary-file-and-rename that keeps a failed run from
//! truncating a target, and the errors for an extension or an `--every` a format cannot hold.
//!
//! Where python3 or one of its modules (numpy, vtk, meshio) is missing, a test says SKIPPED
//! on the terminal and passes, unless `MOTES_REQUIRE_READERS=1` (CI sets it, and
//! pip-installs them), where it fails.

mod common;

use std::path::{Path, PathBuf};

use common::readers::python;
use common::{cpu_fused, motes, TempDir};
use motes::layout::Particle;
use motes::scene::file::load;
use motes::Engine;

/// `values` as 8-digit hex of their bits, space-separated (how the scripts print arrays).
fn hex(values: impl IntoIterator<Item = u32>) -> String {
    values
        .into_iter()
        .map(|v| format!("{v:08x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn bits(v: &[f32]) -> impl Iterator<Item = u32> + '_ {
    v.iter().map(|x| x.to_bits())
}

/// Positions, then velocities, of every particle, as [`hex`].
fn xv_hex(state: &[Particle]) -> (String, String) {
    let x: Vec<f32> = state.iter().flat_map(|p| p.position).collect();
    let v: Vec<f32> = state.iter().flat_map(|p| p.velocity).collect();
    (hex(bits(&x)), hex(bits(&v)))
}

/// `motes run SCENE --backend cpu --steps STEPS --out OUT [extra...]`, which must succeed.
fn run_to(scene: &Path, steps: u64, out: &Path, extra: &[&str]) {
    run_on("cpu", scene, steps, out, extra)
}

/// [`run_to`] on `backend`.
fn run_on(backend: &str, scene: &Path, steps: u64, out: &Path, extra: &[&str]) {
    let steps = steps.to_string();
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--steps",
        &steps,
        "--backend",
        backend,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let (ok, _, err) = motes(&args);
    assert!(ok, "{err}");
    assert!(err.contains("wrote"), "{err}");
}

/// The CPU engine's state after `steps` steps of `scene`, as `motes run` computes it.
fn final_state(scene: &Path, steps: u64) -> Vec<Particle> {
    let scene = load(scene).unwrap();
    let mut engine = cpu_fused(&scene);
    engine.step(steps).unwrap();
    engine.particles().unwrap()
}

/// The frames `motes run --every K` samples of the CPU engine: (step, state), the initial
/// state first.
fn recorded(scene: &Path, steps: u64, every: u64) -> Vec<(u64, Vec<Particle>)> {
    frames_of(cpu_fused(&load(scene).unwrap()).as_mut(), steps, every)
}

/// The frames `engine` records over `steps` steps every `every`, the initial state first.
fn frames_of(engine: &mut dyn Engine, steps: u64, every: u64) -> Vec<(u64, Vec<Particle>)> {
    let mut frames = vec![(0, engine.particles().unwrap())];
    engine
        .record(steps, every, &mut |s, state| {
            frames.push((s, state.to_vec()));
            Ok(())
        })
        .unwrap();
    frames
}

fn fountain() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/fountain.toml")
}

/// The final state as `.npy`: `numpy.load` reads a structured array of shape (N,) with the
/// fields id, x, y, z, vx, vy, vz and mass (u4 and f4, little-endian), and every value has
/// the bits of the CPU engine's state after the same steps (the fountain, 50 steps: moving
/// particles, some on the ground); the directory holds only the file afterwards.
#[test]
fn npy_state_is_what_numpy_loads_bit_for_bit() {
    let dir = TempDir::new("output-npy");
    let out = dir.0.join("state.npy");
    let scene_path = fountain();
    let (ok, _, err) = motes(&[
        "run",
        scene_path.to_str().unwrap(),
        "--steps",
        "50",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("wrote"), "{err}");
    assert_eq!(dir.entries(), ["state.npy"]);
    let scene = load(&scene_path).unwrap();
    let mut engine = cpu_fused(&scene);
    engine.step(50).unwrap();
    let state = engine.particles().unwrap();
    let script = "import sys, numpy as np\n\
                  a = np.load(sys.argv[1])\n\
                  print(a.shape[0], ','.join(a.dtype.names), ','.join(a.dtype[k].str for k in a.dtype.names))\n\
                  for row in a.view(np.uint32).reshape(a.shape[0], 8):\n\
                  \x20   print(' '.join('%08x' % v for v in row))\n";
    let Some(text) = python(&["numpy"], script, &[&out]) else {
        return;
    };
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    assert_eq!(
        head,
        format!(
            "{} id,x,y,z,vx,vy,vz,mass <u4,<f4,<f4,<f4,<f4,<f4,<f4,<f4",
            state.len()
        )
    );
    let mut rows = 0;
    for (i, (line, p)) in lines.zip(&state).enumerate() {
        let mut expect = vec![format!("{i:08x}")];
        for v in p.position.iter().chain(&p.velocity).chain([&p.mass]) {
            expect.push(format!("{:08x}", v.to_bits()));
        }
        assert_eq!(line, expect.join(" "), "particle {i}");
        rows += 1;
    }
    assert_eq!(rows, state.len());
}

/// A run that fails (explicit Euler on a spring at h omega = 100 goes non-finite) leaves the
/// file already under the target name as it was, and no temporary file behind.
#[test]
fn a_failed_run_leaves_the_target_untouched() {
    let dir = TempDir::new("output-failed");
    let scene = dir.0.join("blows_up.toml");
    // k = m (omega / h)^2 / 2 with omega h = 100: |1 - i h omega| > 1 grows every step.
    std::fs::write(
        &scene,
        "[simulation]\ndt = 0.1\nsteps = 60\nintegrator = \"euler\"\n\n\
         [[particles]]\npositions = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.5]]\nmass = 1.0\n\n\
         [[springs]]\npairs = [[0, 1]]\nks = 500000.0\nkd = 0.0\nrest_length = 1.0\n",
    )
    .unwrap();
    for name in [
        "state.npy",
        "state.csv",
        "state.npz",
        "state.vtp",
        "state.pvd",
        "state.ply",
    ] {
        let out = dir.0.join(name);
        std::fs::write(&out, "the last good result\n").unwrap();
        let (ok, _, err) = motes(&[
            "run",
            scene.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!ok, "{name}: the run should fail: {err}");
        assert!(
            err.contains("not finite") || err.contains("non-finite"),
            "{err}"
        );
        assert_eq!(
            std::fs::read_to_string(&out).unwrap(),
            "the last good result\n",
            "{name}"
        );
    }
    assert_eq!(
        dir.entries(),
        [
            "blows_up.toml",
            "state.csv",
            "state.npy",
            "state.npz",
            "state.ply",
            "state.pvd",
            "state.vtp"
        ]
    );
}

/// An extension motes does not write, or a trajectory to a state format: an error naming
/// `--out`, the path and what is allowed, and nothing written.
#[test]
fn out_formats_it_cannot_write_are_errors() {
    let dir = TempDir::new("output-bad");
    let scene = fountain();
    for (args, expect) in [
        (vec!["--out", "x.vtk"], "a file ending in .csv"),
        (
            vec!["--out", "x.vtu"],
            ".pvd (the trajectory, for ParaView)",
        ),
        (
            vec!["--every", "5", "--out", "x.vtp"],
            "a trajectory (--every) goes to a .csv, .npz or .pvd file",
        ),
        (
            vec!["--every", "5", "--out", "x.ply"],
            ".npy, .vtp and .ply hold the final state",
        ),
        (vec!["--out", "noextension"], "a file ending in .csv"),
        (
            vec!["--every", "5", "--out", "x.npy"],
            "a trajectory (--every) goes to a .csv, .npz or .pvd file",
        ),
    ] {
        let args: Vec<String> = args
            .iter()
            .map(|a| {
                if a.starts_with('x') || *a == "noextension" {
                    dir.0.join(a).to_string_lossy().into_owned()
                } else {
                    a.to_string()
                }
            })
            .collect();
        let mut all = vec![
            "run",
            scene.to_str().unwrap(),
            "--steps",
            "2",
            "--backend",
            "cpu",
        ];
        all.extend(args.iter().map(String::as_str));
        let (ok, _, err) = motes(&all);
        assert!(!ok, "{args:?} succeeded");
        assert!(
            err.contains("`--out`") && err.contains(expect),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(dir.entries().is_empty(), "{:?}", dir.entries());
}

/// A trajectory as `.npz`: `numpy.load` reads positions and velocities as (frames, N, 3)
/// float32 arrays, step (uint64) and t (float64) per frame, id and mass per particle, and
/// every value has the bits of the CPU engine's frames (the fountain, 50 steps sampled every
/// 15: steps 0, 15, 30, 45 and 50, the last interval cut short); `zipfile` finds every
/// member's CRC right.
#[test]
fn npz_trajectory_is_what_numpy_loads_bit_for_bit() {
    let dir = TempDir::new("output-npz");
    let out = dir.0.join("trajectory.npz");
    let scene = fountain();
    run_to(&scene, 50, &out, &["--every", "15"]);
    assert_eq!(dir.entries(), ["trajectory.npz"]);
    let frames = recorded(&scene, 50, 15);
    let script = "import sys, zipfile, numpy as np\n\
                  assert zipfile.ZipFile(sys.argv[1]).testzip() is None\n\
                  z = np.load(sys.argv[1])\n\
                  print(' '.join('%s:%s:%s' % (k, z[k].dtype.str, 'x'.join(map(str, z[k].shape))) for k in sorted(z.files)))\n\
                  print(' '.join(map(str, z['step'])))\n\
                  print(' '.join(float(t).hex() for t in z['t']))\n\
                  print(' '.join('%08x' % v for v in z['id']))\n\
                  print(' '.join('%08x' % v for v in z['mass'].view(np.uint32)))\n\
                  for f in range(z['step'].shape[0]):\n\
                  \x20   print(' '.join('%08x' % v for v in z['positions'][f].reshape(-1).view(np.uint32)))\n\
                  \x20   print(' '.join('%08x' % v for v in z['velocities'][f].reshape(-1).view(np.uint32)))\n";
    let Some(text) = python(&["numpy"], script, &[&out]) else {
        return;
    };
    let n = frames[0].1.len();
    let f = frames.len();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        format!("id:<u4:{n} mass:<f4:{n} positions:<f4:{f}x{n}x3 step:<u8:{f} t:<f8:{f} velocities:<f4:{f}x{n}x3")
    );
    let steps: Vec<String> = frames.iter().map(|(s, _)| s.to_string()).collect();
    assert_eq!(lines.next().unwrap(), steps.join(" "));
    assert_eq!(steps.join(" "), "0 15 30 45 50");
    // t = step x dt as the scene writes dt (0.001): exactly the f64 nearest each product.
    let dt: f64 = load(&scene).unwrap().dt.to_string().parse().unwrap();
    let times: Vec<String> = frames
        .iter()
        .map(|(s, _)| python_hex(*s as f64 * dt))
        .collect();
    assert_eq!(lines.next().unwrap(), times.join(" "));
    assert_eq!(lines.next().unwrap(), hex(0..n as u32));
    let mass: Vec<f32> = frames[0].1.iter().map(|p| p.mass).collect();
    assert_eq!(lines.next().unwrap(), hex(bits(&mass)));
    for (step, state) in &frames {
        let (x, v) = xv_hex(state);
        assert_eq!(lines.next().unwrap(), x, "positions at step {step}");
        assert_eq!(lines.next().unwrap(), v, "velocities at step {step}");
    }
    assert!(lines.next().is_none());
}

/// Python's `float.hex()` of `v`: `0x1.<13 hex digits>p<exp>` (normal values and zero).
fn python_hex(v: f64) -> String {
    if v == 0.0 {
        return "0x0.0p+0".into();
    }
    let b = v.to_bits();
    let exp = ((b >> 52) & 0x7ff) as i64 - 1023;
    let mant = b & ((1u64 << 52) - 1);
    let sign = if v < 0.0 { "-" } else { "" };
    format!("{sign}0x1.{mant:013x}p{exp:+}")
}

/// The VTK reader's view of a `.vtp` file (argv[1]): the point count, the vertex cells, the
/// point-data arrays' names and types, then the points, velocity, speed, mass and id as hex.
const VTK_READ: &str = "import sys, numpy as np\n\
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader\n\
    from vtkmodules.util.numpy_support import vtk_to_numpy\n\
    def show(path):\n\
    \x20   r = vtkXMLPolyDataReader()\n\
    \x20   r.SetFileName(path)\n\
    \x20   r.Update()\n\
    \x20   o = r.GetOutput()\n\
    \x20   pd = o.GetPointData()\n\
    \x20   names = [pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())]\n\
    \x20   print(o.GetNumberOfPoints(), o.GetNumberOfVerts(), o.GetVerts().GetNumberOfConnectivityIds(), ' '.join('%s:%s:%d' % (k, pd.GetArray(k).GetDataTypeAsString(), pd.GetArray(k).GetNumberOfComponents()) for k in names), pd.GetScalars().GetName(), pd.GetVectors().GetName())\n\
    \x20   arrays = [vtk_to_numpy(o.GetPoints().GetData())] + [vtk_to_numpy(pd.GetArray(k)) for k in ('velocity', 'speed', 'mass', 'id')]\n\
    \x20   for a in arrays:\n\
    \x20       print(' '.join('%08x' % v for v in np.ascontiguousarray(a).reshape(-1).view(np.uint32)))\n";

/// What [`VTK_READ`] prints for `state`.
fn vtk_expect(state: &[Particle]) -> Vec<String> {
    let n = state.len();
    let (x, v) = xv_hex(state);
    let speed: Vec<f32> = state
        .iter()
        .map(|p| motes::output::vtk::speed(p.velocity))
        .collect();
    let mass: Vec<f32> = state.iter().map(|p| p.mass).collect();
    vec![
        format!("{n} {n} {n} velocity:float:3 speed:float:1 mass:float:1 id:unsigned int:1 speed velocity"),
        x,
        v,
        hex(bits(&speed)),
        hex(bits(&mass)),
        hex(0..n as u32),
    ]
}

/// The final state as `.vtp`: VTK's XML PolyData reader (ParaView's) finds N points in N
/// vertex cells, with velocity (3 components), speed, mass and id as point data (speed the
/// active scalars, velocity the active vectors), every value with the bits of the CPU
/// engine's state, and speed = |v| as motes computes it.
#[test]
fn vtp_state_is_what_vtk_reads_bit_for_bit() {
    let dir = TempDir::new("output-vtp");
    let out = dir.0.join("state.vtp");
    let scene = fountain();
    run_to(&scene, 50, &out, &[]);
    assert_eq!(dir.entries(), ["state.vtp"]);
    let script = format!("{VTK_READ}show(sys.argv[1])\n");
    let Some(text) = python(&["numpy", "vtk"], &script, &[&out]) else {
        return;
    };
    let state = final_state(&scene, 50);
    // |v| itself, checked here in f64 (the f32 rounding of a sqrt of a sum of three squares
    // is within 2 ulp of it), so speed is the speed and not just motes' own formula twice.
    for p in &state {
        let v = p.velocity.map(|c| c as f64);
        let exact = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let s = motes::output::vtk::speed(p.velocity) as f64;
        assert!(
            (s - exact).abs() <= 2.0 * f32::EPSILON as f64 * exact,
            "{s} {exact}"
        );
    }
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines, vtk_expect(&state));
}

/// A trajectory as `.pvd`: the collection (parsed as XML by Python's standard library) lists
/// one dataset a frame with t = step x dt, in order, each a file under `STEM/` that VTK's
/// reader reads with the bits of the CPU engine's frame (the fountain, 30 steps every 10).
#[test]
fn pvd_collection_is_a_time_series_of_vtp_frames() {
    let dir = TempDir::new("output-pvd");
    let out = dir.0.join("run.pvd");
    let scene = fountain();
    run_to(&scene, 30, &out, &["--every", "10"]);
    assert_eq!(dir.entries(), ["run", "run.pvd"]);
    let script = format!(
        "{VTK_READ}import os, xml.etree.ElementTree as ET\n\
         root = ET.parse(sys.argv[1]).getroot()\n\
         assert root.get('type') == 'Collection'\n\
         for d in root.iter('DataSet'):\n\
         \x20   print('frame', float(d.get('timestep')).hex(), d.get('file'))\n\
         \x20   show(os.path.join(os.path.dirname(sys.argv[1]), d.get('file')))\n"
    );
    let Some(text) = python(&["numpy", "vtk"], &script, &[&out]) else {
        return;
    };
    let dt: f64 = load(&scene).unwrap().dt.to_string().parse().unwrap();
    let mut expect = Vec::new();
    for (step, state) in recorded(&scene, 30, 10) {
        expect.push(format!(
            "frame {} run/run_{step:06}.vtp",
            python_hex(step as f64 * dt)
        ));
        expect.extend(vtk_expect(&state));
    }
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4 * 7);
    assert_eq!(lines, expect);
}

/// The final state as `.ply`: meshio reads N float32 points and vx, vy, vz, mass (float32)
/// and id (uint32) as point data, with the bits of the CPU engine's state.
#[test]
fn ply_state_is_what_meshio_reads_bit_for_bit() {
    let dir = TempDir::new("output-ply");
    let out = dir.0.join("state.ply");
    let scene = fountain();
    run_to(&scene, 50, &out, &[]);
    assert_eq!(dir.entries(), ["state.ply"]);
    let script = "import sys, meshio, numpy as np\n\
                  m = meshio.read(sys.argv[1])\n\
                  print(m.points.shape[0], m.points.dtype.str, ' '.join('%s:%s' % (k, v.dtype.str) for k, v in m.point_data.items()))\n\
                  print(' '.join('%08x' % v for v in np.ascontiguousarray(m.points).reshape(-1).view(np.uint32)))\n\
                  v = np.stack([m.point_data[k] for k in ('vx', 'vy', 'vz')], axis=1)\n\
                  print(' '.join('%08x' % x for x in v.reshape(-1).view(np.uint32)))\n\
                  print(' '.join('%08x' % x for x in m.point_data['mass'].view(np.uint32)))\n\
                  print(' '.join('%08x' % x for x in m.point_data['id']))\n";
    let Some(text) = python(&["numpy", "meshio"], script, &[&out]) else {
        return;
    };
    let state = final_state(&scene, 50);
    let n = state.len();
    let (x, v) = xv_hex(&state);
    let mass: Vec<f32> = state.iter().map(|p| p.mass).collect();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines,
        [
            format!("{n} <f4 vx:<f4 vy:<f4 vz:<f4 mass:<f4 id:<u4"),
            x,
            v,
            hex(bits(&mass)),
            hex(0..n as u32),
        ]
    );
}

/// The GPU engine's trajectory (`--backend gpu`, its batched `record`, samples copied out
/// several to a submission) as `.npz`: the frames NumPy reads are, bit for bit, the ones the
/// GPU engine records in this process (two GPU runs are bit-identical), at steps 0, 7, ...,
/// 49 and 50.
#[test]
fn npz_trajectory_of_the_gpu_engine_is_its_record() {
    if common::gpu_context().is_none() {
        return;
    }
    let dir = TempDir::new("output-npz-gpu");
    let out = dir.0.join("gpu.npz");
    let scene_path = fountain();
    run_on("gpu", &scene_path, 50, &out, &["--every", "7"]);
    let frames = frames_of(common::gpu(&load(&scene_path).unwrap()).as_mut(), 50, 7);
    let script = "import sys, numpy as np\n\
                  z = np.load(sys.argv[1])\n\
                  print(' '.join(map(str, z['step'])))\n\
                  for f in range(z['step'].shape[0]):\n\
                  \x20   print(' '.join('%08x' % v for v in z['positions'][f].reshape(-1).view(np.uint32)))\n\
                  \x20   print(' '.join('%08x' % v for v in z['velocities'][f].reshape(-1).view(np.uint32)))\n";
    let Some(text) = python(&["numpy"], script, &[&out]) else {
        return;
    };
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "0 7 14 21 28 35 42 49 50");
    for (step, state) in &frames {
        let (x, v) = xv_hex(state);
        assert_eq!(lines.next().unwrap(), x, "positions at step {step}");
        assert_eq!(lines.next().unwrap(), v, "velocities at step {step}");
    }
    assert!(lines.next().is_none());
}

/// A still column of water, 4 x 4 x 2 particles 1 cm apart (m = rho0 spacing^3 = 1 g) on a
/// floor, `wcsph` with c0 = 20 m/s: it starts at rest in hydrostatic balance, the surface
/// half a spacing above the top layer (y = 0.02 m), so the bottom layer (y = 0.005) is 0.015
/// m deep and the top one (y = 0.015) 0.005 m.
const WCSPH_COLUMN: &str = "[simulation]\n\
    dt = 0.0001\nsteps = 20\nintegrator = \"symplectic_euler\"\n\
    [gravity]\ng = [0.0, -9.81, 0.0]\n\
    [interaction]\nkind = \"wcsph\"\nrange = 0.03\nsound_speed = 20.0\n\
    [[planes]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nrestitution = 0.0\nfriction = 0.5\n\
    [[particles]]\n\
    grid = { origin = [0.005, 0.005, 0.005], u = [0.01, 0.0, 0.0], v = [0.0, 0.0, 0.01], nu = 4, nv = 4 }\n\
    mass = 0.001\n\
    [[particles]]\n\
    grid = { origin = [0.005, 0.015, 0.005], u = [0.01, 0.0, 0.0], v = [0.0, 0.0, 0.01], nu = 4, nv = 4 }\n\
    mass = 0.001\n";

const RHO0: f64 = 1000.0;
const G: f64 = 9.81;
const C0: f64 = 20.0;

/// One sample of a fluid run: the step, the particles, each one's [density, pressure].
type FluidFrame = (u64, Vec<Particle>, Vec<[f32; 2]>);

/// The frames `motes run --every every` samples of a fluid scene on `engine`: the state and
/// [`Engine::fluid`] at step 0, then after every `every` steps and at the end.
fn fluid_frames(engine: &mut dyn Engine, steps: u64, every: u64) -> Vec<FluidFrame> {
    let sample = |engine: &mut dyn Engine, step| {
        let fluid = engine
            .fluid()
            .unwrap()
            .expect("a wcsph scene has fluid data");
        (step, engine.particles().unwrap(), fluid)
    };
    let mut frames = vec![sample(engine, 0)];
    let mut done = 0;
    while done < steps {
        let n = every.min(steps - done);
        engine.step(n).unwrap();
        done += n;
        frames.push(sample(engine, done));
    }
    frames
}

/// The densities, then the pressures, of a frame as [`hex`].
fn fluid_hex(fluid: &[[f32; 2]]) -> (String, String) {
    let rho: Vec<f32> = fluid.iter().map(|d| d[0]).collect();
    let p: Vec<f32> = fluid.iter().map(|d| d[1]).collect();
    (hex(bits(&rho)), hex(bits(&p)))
}

/// What a weakly compressible fluid's density and pressure must be, on the engine's values
/// (which the readers then must give back bit for bit): every density within 1% of rho0
/// (c0 = 20 m/s holds the column far below that), and each pressure Tait's of its density,
/// B ((rho / rho0)^7 - 1) with B = rho0 c0^2 / 7 = 57,143 Pa, computed here in f64 (to 0.1
/// Pa: the f32 rounding of the engine's r^7 is under 0.02 Pa).
fn assert_weakly_compressible(fluid: &[[f32; 2]]) {
    let b = RHO0 * C0 * C0 / 7.0;
    for (i, &[rho, p]) in fluid.iter().enumerate() {
        let (rho, p) = (rho as f64, p as f64);
        assert!(
            (rho - RHO0).abs() < 0.01 * RHO0,
            "particle {i}: density {rho}"
        );
        let tait = b * ((rho / RHO0).powi(7) - 1.0);
        assert!((p - tait).abs() < 0.1, "particle {i}: p {p}, Tait's {tait}");
    }
}

/// The column at rest at step 0: each particle's pressure is rho0 g depth (147.15 Pa on the
/// bottom layer, 49.05 Pa on the top, to 0.1%), so every density is at least rho0 and every
/// pressure positive.
fn assert_hydrostatic(state: &[Particle], fluid: &[[f32; 2]]) {
    let surface = 0.02;
    for (i, (p, &[rho, pressure])) in state.iter().zip(fluid).enumerate() {
        let depth = surface - p.position[1] as f64;
        let expect = RHO0 * G * depth;
        assert!(
            ((pressure as f64) - expect).abs() < 1e-3 * expect,
            "particle {i} at depth {depth}: p {pressure}, rho0 g depth {expect}"
        );
        assert!(
            rho as f64 >= RHO0 && pressure > 0.0,
            "particle {i}: {rho} {pressure}"
        );
    }
    let bottom = state.iter().filter(|p| p.position[1] == 0.005).count();
    assert_eq!(bottom, 16, "16 particles on the bottom layer");
}

/// The final state of [`WCSPH_COLUMN`] on the CPU engine after `steps`: the particles and
/// their [density, pressure].
fn fluid_state(scene: &Path, steps: u64) -> (Vec<Particle>, Vec<[f32; 2]>) {
    let mut engine = cpu_fused(&load(scene).unwrap());
    engine.step(steps).unwrap();
    let fluid = engine
        .fluid()
        .unwrap()
        .expect("a wcsph scene has fluid data");
    assert_weakly_compressible(&fluid);
    (engine.particles().unwrap(), fluid)
}

/// A fluid's CSV: the state's header is `id,x,y,z,vx,vy,vz,density,pressure` and the
/// trajectory's `step,t,id,x,y,z,vx,vy,vz,density,pressure`, as `numpy.genfromtxt` reads
/// the names; every density and pressure it reads (as float32) has the bits of the CPU
/// engine's at that step (the still column, 20 steps, the trajectory every 7: steps 0, 7,
/// 14, 20), step 0 in hydrostatic balance.
#[test]
fn fluid_csv_has_density_and_pressure_columns() {
    let dir = TempDir::new("output-fluid-csv");
    let scene = dir.write("column.toml", WCSPH_COLUMN);
    let state_out = dir.path("state.csv");
    let traj_out = dir.path("trajectory.csv");
    run_to(&scene, 20, &state_out, &[]);
    run_to(&scene, 20, &traj_out, &["--every", "7"]);
    let text = std::fs::read_to_string(&state_out).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "id,x,y,z,vx,vy,vz,density,pressure"
    );
    let text = std::fs::read_to_string(&traj_out).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "step,t,id,x,y,z,vx,vy,vz,density,pressure"
    );
    let script = "import sys, numpy as np\n\
                  for path in sys.argv[1:]:\n\
                  \x20   a = np.genfromtxt(path, delimiter=',', names=True)\n\
                  \x20   print(','.join(a.dtype.names), a.shape[0])\n\
                  \x20   if 'step' in a.dtype.names:\n\
                  \x20       print(' '.join(str(int(s)) for s in np.unique(a['step'])))\n\
                  \x20   for k in ('x', 'vy', 'density', 'pressure'):\n\
                  \x20       print(' '.join('%08x' % v for v in a[k].astype(np.float32).view(np.uint32)))\n";
    let Some(text) = python(&["numpy"], script, &[&state_out, &traj_out]) else {
        return;
    };
    let (state, fluid) = fluid_state(&scene, 20);
    let n = state.len();
    let frames = fluid_frames(cpu_fused(&load(&scene).unwrap()).as_mut(), 20, 7);
    assert_hydrostatic(&frames[0].1, &frames[0].2);
    let column = |frames: &[(&[Particle], &[[f32; 2]])]| {
        let x: Vec<f32> = frames
            .iter()
            .flat_map(|(s, _)| s.iter().map(|p| p.position[0]))
            .collect();
        let vy: Vec<f32> = frames
            .iter()
            .flat_map(|(s, _)| s.iter().map(|p| p.velocity[1]))
            .collect();
        let all: Vec<[f32; 2]> = frames.iter().flat_map(|(_, f)| f.iter().copied()).collect();
        let (rho, p) = fluid_hex(&all);
        [hex(bits(&x)), hex(bits(&vy)), rho, p]
    };
    let mut expect = vec![format!("id,x,y,z,vx,vy,vz,density,pressure {n}")];
    expect.extend(column(&[(&state, &fluid)]));
    expect.push(format!(
        "step,t,id,x,y,z,vx,vy,vz,density,pressure {}",
        n * frames.len()
    ));
    expect.push("0 7 14 20".into());
    let traj: Vec<(&[Particle], &[[f32; 2]])> = frames
        .iter()
        .map(|(_, s, f)| (s.as_slice(), f.as_slice()))
        .collect();
    expect.extend(column(&traj));
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines, expect);
}

/// A fluid's `.npy` and `.npz`: `numpy.load` reads the state as a structured array whose
/// records end in `density` and `pressure` (`<f4`, after `mass`), and the trajectory with
/// `density` and `pressure` arrays of shape (frames, N), float32, beside the six arrays every
/// trajectory has; every value has the bits of the CPU engine's (the still column, 20 steps;
/// the trajectory every 7: steps 0, 7, 14 and 20), step 0 in hydrostatic balance (p = rho0 g
/// depth).
#[test]
fn fluid_npy_and_npz_hold_density_and_pressure() {
    let dir = TempDir::new("output-fluid-npz");
    let scene = dir.write("column.toml", WCSPH_COLUMN);
    let npy = dir.path("state.npy");
    let npz = dir.path("trajectory.npz");
    run_to(&scene, 20, &npy, &[]);
    run_to(&scene, 20, &npz, &["--every", "7"]);
    assert_eq!(
        dir.entries(),
        ["column.toml", "state.npy", "trajectory.npz"]
    );
    let script = "import sys, zipfile, numpy as np\n\
                  a = np.load(sys.argv[1])\n\
                  print(a.shape[0], a.dtype.itemsize, ','.join('%s:%s' % (k, a.dtype[k].str) for k in a.dtype.names))\n\
                  for k in ('x', 'density', 'pressure'):\n\
                  \x20   print(' '.join('%08x' % v for v in a[k].view(np.uint32)))\n\
                  assert zipfile.ZipFile(sys.argv[2]).testzip() is None\n\
                  z = np.load(sys.argv[2])\n\
                  print(' '.join('%s:%s:%s' % (k, z[k].dtype.str, 'x'.join(map(str, z[k].shape))) for k in sorted(z.files)))\n\
                  print(' '.join(map(str, z['step'])))\n\
                  for f in range(z['step'].shape[0]):\n\
                  \x20   for k in ('positions', 'density', 'pressure'):\n\
                  \x20       print(' '.join('%08x' % v for v in z[k][f].reshape(-1).view(np.uint32)))\n";
    let Some(text) = python(&["numpy"], script, &[&npy, &npz]) else {
        return;
    };
    let (state, fluid) = fluid_state(&scene, 20);
    let frames = fluid_frames(cpu_fused(&load(&scene).unwrap()).as_mut(), 20, 7);
    assert_hydrostatic(&frames[0].1, &frames[0].2);
    for (_, _, f) in &frames {
        assert_weakly_compressible(f);
    }
    let (n, f) = (state.len(), frames.len());
    let x: Vec<f32> = state.iter().map(|p| p.position[0]).collect();
    let (rho, p) = fluid_hex(&fluid);
    let mut expect = vec![
        format!("{n} 40 id:<u4,x:<f4,y:<f4,z:<f4,vx:<f4,vy:<f4,vz:<f4,mass:<f4,density:<f4,pressure:<f4"),
        hex(bits(&x)),
        rho,
        p,
        format!("density:<f4:{f}x{n} id:<u4:{n} mass:<f4:{n} positions:<f4:{f}x{n}x3 pressure:<f4:{f}x{n} step:<u8:{f} t:<f8:{f} velocities:<f4:{f}x{n}x3"),
        "0 7 14 20".into(),
    ];
    for (_, state, fluid) in &frames {
        let (x, _) = xv_hex(state);
        let (rho, p) = fluid_hex(fluid);
        expect.extend([x, rho, p]);
    }
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines, expect);
}

/// The VTK reader's view of a fluid `.vtp` (argv[1]): the point-data arrays' names, types
/// and components, then density and pressure as hex.
const VTK_FLUID_READ: &str = "import sys, numpy as np\n\
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader\n\
    from vtkmodules.util.numpy_support import vtk_to_numpy\n\
    def show(path):\n\
    \x20   r = vtkXMLPolyDataReader()\n\
    \x20   r.SetFileName(path)\n\
    \x20   r.Update()\n\
    \x20   o = r.GetOutput()\n\
    \x20   pd = o.GetPointData()\n\
    \x20   names = [pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())]\n\
    \x20   print(o.GetNumberOfPoints(), ' '.join('%s:%s:%d' % (k, pd.GetArray(k).GetDataTypeAsString(), pd.GetArray(k).GetNumberOfComponents()) for k in names), pd.GetScalars().GetName())\n\
    \x20   for a in [vtk_to_numpy(o.GetPoints().GetData())] + [vtk_to_numpy(pd.GetArray(k)) for k in ('id', 'density', 'pressure')]:\n\
    \x20       print(' '.join('%08x' % v for v in np.ascontiguousarray(a).reshape(-1).view(np.uint32)))\n";

/// What [`VTK_FLUID_READ`] prints for a fluid frame.
fn vtk_fluid_expect(state: &[Particle], fluid: &[[f32; 2]]) -> Vec<String> {
    let n = state.len();
    let (x, _) = xv_hex(state);
    let (rho, p) = fluid_hex(fluid);
    vec![
        format!("{n} velocity:float:3 speed:float:1 mass:float:1 id:unsigned int:1 density:float:1 pressure:float:1 speed"),
        x,
        hex(0..n as u32),
        rho,
        p,
    ]
}

/// A fluid's `.vtp` and `.pvd`: VTK's XML reader (ParaView's) finds `density` and `pressure`
/// (Float32, one component) as point data after velocity, speed, mass and id, with the bits
/// of the CPU engine's, in the final state (the still column, 20 steps) and in every frame of
/// the collection (every 10 steps: 0, 10, 20), with the points and ids as before.
#[test]
fn fluid_vtp_and_pvd_hold_density_and_pressure() {
    let dir = TempDir::new("output-fluid-vtp");
    let scene = dir.write("column.toml", WCSPH_COLUMN);
    let vtp = dir.path("state.vtp");
    let pvd = dir.path("run.pvd");
    run_to(&scene, 20, &vtp, &[]);
    run_to(&scene, 20, &pvd, &["--every", "10"]);
    assert_eq!(
        dir.entries(),
        ["column.toml", "run", "run.pvd", "state.vtp"]
    );
    let script = format!(
        "{VTK_FLUID_READ}import os, xml.etree.ElementTree as ET\n\
         show(sys.argv[1])\n\
         for d in ET.parse(sys.argv[2]).getroot().iter('DataSet'):\n\
         \x20   print('frame', d.get('file'))\n\
         \x20   show(os.path.join(os.path.dirname(sys.argv[2]), d.get('file')))\n"
    );
    let Some(text) = python(&["numpy", "vtk"], &script, &[&vtp, &pvd]) else {
        return;
    };
    let (state, fluid) = fluid_state(&scene, 20);
    let mut expect = vtk_fluid_expect(&state, &fluid);
    let frames = fluid_frames(cpu_fused(&load(&scene).unwrap()).as_mut(), 20, 10);
    assert_hydrostatic(&frames[0].1, &frames[0].2);
    for (step, state, fluid) in &frames {
        expect.push(format!("frame run/run_{step:06}.vtp"));
        expect.extend(vtk_fluid_expect(state, fluid));
    }
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5 + 3 * 6);
    assert_eq!(lines, expect);
}

/// A fluid's `.ply`: meshio reads `density` and `pressure` (float32) as point data after
/// vx, vy, vz and mass, with the bits of the CPU engine's (the still column, 20 steps), and
/// the points and ids as before.
#[test]
fn fluid_ply_holds_density_and_pressure() {
    let dir = TempDir::new("output-fluid-ply");
    let scene = dir.write("column.toml", WCSPH_COLUMN);
    let out = dir.path("state.ply");
    run_to(&scene, 20, &out, &[]);
    let script = "import sys, meshio, numpy as np\n\
                  m = meshio.read(sys.argv[1])\n\
                  print(m.points.shape[0], ' '.join('%s:%s' % (k, v.dtype.str) for k, v in m.point_data.items()))\n\
                  print(' '.join('%08x' % v for v in np.ascontiguousarray(m.points).reshape(-1).view(np.uint32)))\n\
                  for k in ('id', 'density', 'pressure'):\n\
                  \x20   print(' '.join('%08x' % x for x in m.point_data[k].view(np.uint32)))\n";
    let Some(text) = python(&["numpy", "meshio"], script, &[&out]) else {
        return;
    };
    let (state, fluid) = fluid_state(&scene, 20);
    let n = state.len();
    let (x, _) = xv_hex(&state);
    let (rho, p) = fluid_hex(&fluid);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines,
        [
            format!("{n} vx:<f4 vy:<f4 vz:<f4 mass:<f4 density:<f4 pressure:<f4 id:<u4"),
            x,
            hex(0..n as u32),
            rho,
            p,
        ]
    );
}

/// An `[interaction]` that is not a fluid (`soft_sphere`, the same column) writes what a
/// scene without one does: no density or pressure in any format (the CSV headers, the
/// `.npy` fields, the `.npz` arrays, the `.vtp` point data, the `.ply` properties).
#[test]
fn a_non_fluid_interaction_writes_no_density_or_pressure() {
    let dir = TempDir::new("output-soft-sphere");
    let text = WCSPH_COLUMN.replace(
        "kind = \"wcsph\"\nrange = 0.03\nsound_speed = 20.0\n",
        "kind = \"soft_sphere\"\nrange = 0.01\nstiffness = 100.0\ndamping = 0.01\n",
    );
    assert!(text.contains("soft_sphere"));
    let scene = dir.write("spheres.toml", &text);
    let out = |name: &str| dir.path(name);
    for name in ["state.csv", "state.npy", "state.vtp", "state.ply"] {
        run_to(&scene, 20, &out(name), &[]);
    }
    for name in ["trajectory.csv", "trajectory.npz"] {
        run_to(&scene, 20, &out(name), &["--every", "10"]);
    }
    let first_line = |name: &str| {
        let text = std::fs::read(out(name)).unwrap();
        let text = String::from_utf8_lossy(&text);
        text.lines().next().unwrap().to_string()
    };
    assert_eq!(first_line("state.csv"), "id,x,y,z,vx,vy,vz");
    assert_eq!(first_line("trajectory.csv"), "step,t,id,x,y,z,vx,vy,vz");
    let ply = std::fs::read(out("state.ply")).unwrap();
    let header_end = ply.windows(11).position(|w| w == b"end_header\n").unwrap();
    let header = String::from_utf8_lossy(&ply[..header_end]);
    assert!(
        !header.contains("density") && !header.contains("pressure"),
        "{header}"
    );
    // 32 particles of 32-byte records after the header.
    assert_eq!(ply.len() - header_end - 11, 32 * 32);
    let vtp = String::from_utf8_lossy(&std::fs::read(out("state.vtp")).unwrap()).into_owned();
    assert!(!vtp.contains("density") && !vtp.contains("pressure"));
    let script = "import sys, numpy as np\n\
                  a = np.load(sys.argv[1])\n\
                  print(a.shape[0], a.dtype.itemsize, ','.join(a.dtype.names))\n\
                  print(' '.join(sorted(np.load(sys.argv[2]).files)))\n";
    let Some(text) = python(
        &["numpy"],
        script,
        &[&out("state.npy"), &out("trajectory.npz")],
    ) else {
        return;
    };
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines,
        [
            "32 32 id,x,y,z,vx,vy,vz,mass",
            "id mass positions step t velocities"
        ]
    );
}

/// The GPU engine's fluid trajectory (`--backend gpu --every 7`) as `.npz`: the densities and
/// pressures NumPy reads are, bit for bit, those the GPU engine reports in this process at
/// steps 0, 7, 14 and 20 (two GPU runs are bit-identical), the column at rest at step 0.
#[test]
fn fluid_npz_of_the_gpu_engine_is_its_density_and_pressure() {
    if common::gpu_context().is_none() {
        return;
    }
    let dir = TempDir::new("output-fluid-gpu");
    let scene = dir.write("column.toml", WCSPH_COLUMN);
    let out = dir.path("gpu.npz");
    run_on("gpu", &scene, 20, &out, &["--every", "7"]);
    let frames = fluid_frames(common::gpu(&load(&scene).unwrap()).as_mut(), 20, 7);
    assert_hydrostatic(&frames[0].1, &frames[0].2);
    for (_, _, f) in &frames {
        assert_weakly_compressible(f);
    }
    let script = "import sys, numpy as np\n\
                  z = np.load(sys.argv[1])\n\
                  print(' '.join(map(str, z['step'])), z['density'].dtype.str, 'x'.join(map(str, z['pressure'].shape)))\n\
                  for f in range(z['step'].shape[0]):\n\
                  \x20   for k in ('positions', 'density', 'pressure'):\n\
                  \x20       print(' '.join('%08x' % v for v in z[k][f].reshape(-1).view(np.uint32)))\n";
    let Some(text) = python(&["numpy"], script, &[&out]) else {
        return;
    };
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "0 7 14 20 <f4 4x32");
    for (step, state, fluid) in &frames {
        let (x, _) = xv_hex(state);
        let (rho, p) = fluid_hex(fluid);
        assert_eq!(lines.next().unwrap(), x, "positions at step {step}");
        assert_eq!(lines.next().unwrap(), rho, "density at step {step}");
        assert_eq!(lines.next().unwrap(), p, "pressure at step {step}");
    }
    assert!(lines.next().is_none());
}
