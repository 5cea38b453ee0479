//! The roofline's ceilings (`engine::gpu::roofline`, `engine::roofline`) do the work they
//! are timed for: the GPU copy kernel's output is its input bit for bit, every element of
//! 100,003 particles' worth in three shapes; the spring gather's sums over the engine's own
//! CSR rows and the grid gather's over the engine's own grid equal the same f32 sums on the
//! CPU, bit for bit; the CPU copy copies (and reads what it folds); and `motes bench` prints
//! the ceiling lines for both engines. No timing is asserted.

mod common;

use common::motes;

use motes::engine::cpu::grid::slot_of;
use motes::engine::gpu::roofline::{self as gpu_roofline, Gather, GpuCopy, GpuGather};
use motes::engine::gpu::GpuEngine;
use motes::engine::roofline::{self, copy_into, gather_springs_into, Layout};
use motes::layout::dispatch::dispatch_groups;
use motes::layout::{InteractionParams, Particle};
use motes::plan::lower;
use motes::plan::{Buffer, Setup, Terms, Traffic};
use motes::scene::file::load;
use motes::{Engine, Scene};

/// Not a multiple of the workgroup size, nor of the CPU copy's block.
const N: u32 = 100_003;

/// The three shapes of copy: as many reads as writes, more reads (folded in), more writes
/// (reads repeated).
const LAYOUTS: [Layout; 3] = [
    Layout {
        reads: 2,
        writes: 2,
    },
    Layout {
        reads: 5,
        writes: 2,
    },
    Layout {
        reads: 1,
        writes: 3,
    },
];

fn pattern(len: usize, seed: u32) -> Vec<[u32; 4]> {
    (0..len as u32)
        .map(|k| {
            let h = k.wrapping_mul(0x9e37_79b9) ^ seed;
            [h, h.rotate_left(7), !k, k.wrapping_add(seed)]
        })
        .collect()
}

/// What the copy must write: element k of particle i is read element k % reads.
fn expected_copy(layout: Layout, n: usize, input: &[[u32; 4]]) -> Vec<[u32; 4]> {
    let (r, w) = (layout.reads as usize, layout.writes as usize);
    let mut out = vec![[0; 4]; w * n];
    for k in 0..w {
        for i in 0..n {
            out[k * n + i] = input[(k % r) * n + i];
        }
    }
    out
}

fn scene(name: &str) -> Scene {
    load(std::path::Path::new(&format!(
        "{}/examples/scenes/{name}",
        env!("CARGO_MANIFEST_DIR")
    )))
    .expect("example scene")
}

/// Every roofline module, as `engine::gpu::roofline` composes it, parses and validates, with
/// its one entry point at the engine's workgroup size (tests/layout.rs leaves
/// `shaders/roofline/` to this test).
#[test]
fn roofline_modules_validate_at_the_engines_workgroup_size() {
    let mut modules: Vec<(String, String, &str)> = LAYOUTS
        .iter()
        .map(|l| {
            (
                format!("copy {l:?}"),
                gpu_roofline::copy_module(*l),
                "roofline_copy",
            )
        })
        .collect();
    modules.push((
        "gather_springs".into(),
        gpu_roofline::gather_springs_module(),
        "roofline_gather_springs",
    ));
    modules.push((
        "gather_interaction".into(),
        gpu_roofline::gather_interaction_module(),
        "roofline_gather_interaction",
    ));
    for (name, source, entry) in modules {
        let module = naga::front::wgsl::parse_str(&source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string_with_path(&source, &name)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string_with_path(&source, &name)));
        let points: Vec<_> = module.entry_points.iter().collect();
        assert_eq!(points.len(), 1, "{name}");
        assert_eq!(points[0].name, entry, "{name}");
        assert_eq!(
            points[0].workgroup_size,
            [motes::layout::dispatch::WORKGROUP_SIZE, 1, 1],
            "{name}"
        );
    }
}

#[test]
fn layout_rounds_the_traffic_up_to_16_bytes() {
    let t = Traffic {
        particle_read: 52,
        particle_written: 16,
        spring_read: 96,
    };
    assert_eq!(
        Layout::of(t),
        Layout {
            reads: 4,
            writes: 1
        }
    );
    assert_eq!(Layout::of(t).bytes_per_particle(), 80);
    assert_eq!(
        Layout::of(Traffic::default()),
        Layout {
            reads: 1,
            writes: 1
        }
    );
}

#[test]
fn gpu_copy_writes_its_input_bit_for_bit() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    for (s, layout) in LAYOUTS.into_iter().enumerate() {
        let input = pattern((layout.reads * N) as usize, s as u32);
        let copy = GpuCopy::with_input(&ctx, N, layout, &input).expect("copy kernel");
        // The engine's dispatch over N particles.
        assert_eq!(copy.workgroups(), dispatch_groups(N));
        copy.run(2).expect("copy runs");
        let out = copy.output().expect("readback");
        let want = expected_copy(layout, N as usize, &input);
        assert_eq!(out.len(), want.len());
        let bad = out.iter().zip(&want).position(|(a, b)| a != b);
        assert_eq!(bad, None, "{layout:?}: first differing element");
    }
}

#[test]
fn gpu_copy_from_traffic_and_its_ceiling() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let t = Traffic {
        particle_read: 32,
        particle_written: 32,
        spring_read: 999,
    };
    let c = gpu_roofline::gpu_copy(&ctx, 1000, t, 1).expect("copy ceiling");
    // The copy's own bytes: 2 + 2 elements of 16 B a particle; the spring part is not its.
    assert_eq!(c.bytes_per_step, 64.0 * 1000.0);
    assert!(c.secs_per_step > 0.0 && c.gbps.is_finite() && c.gbps > 0.0);
}

/// The CPU's spring-gather sum of the scene's rows, `times` times over.
fn cpu_springs(setup: &Setup, particles: &[Particle], times: usize) -> Vec<[f32; 4]> {
    let (offsets, entries) = (&setup.springs.offsets, &setup.springs.entries);
    let mut acc = vec![[0f32; 4]; particles.len()];
    for _ in 0..times {
        gather_springs_into(particles, offsets, entries, &mut acc);
    }
    acc
}

#[test]
fn gpu_spring_gather_equals_the_cpu_sum_over_the_same_rows() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let setup = lower(&scene("cloth.toml"));
    assert!(!setup.springs.entries.is_empty());
    let mut engine = GpuEngine::new(&ctx, &setup).expect("engine");
    engine.step(1).expect("a step");
    let gather = GpuGather::new(&engine, &setup.counts)
        .expect("gather kernel")
        .expect("a scene with springs has a gather");
    assert_eq!(gather.gather(), Gather::Springs);
    gather.run(2).expect("gather runs");
    let out = gather.output().expect("readback");
    // Over the state the gather bound: the engine's current particles.
    let particles = engine.particles().expect("particles");
    let want = cpu_springs(&setup, &particles, 2);
    assert_eq!(out.len(), want.len());
    for (i, (a, b)) in out.iter().zip(&want).enumerate() {
        assert_eq!(
            a.map(f32::to_bits),
            b.map(f32::to_bits),
            "particle {i}: {a:?} against {b:?}"
        );
    }
    // Not all zero: the gather read the rows.
    assert!(want.iter().any(|a| a[0] != 0.0));
}

#[test]
fn gpu_grid_gather_equals_the_cpu_sum_over_the_same_cells() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = common::scenes::sph_column(8, 8, 4, 0.2, 0.2);
    let setup = lower(&scene);
    let mut engine = GpuEngine::new(&ctx, &setup).expect("engine");
    // The grid as the engine's last build left it.
    engine.step(1).expect("a step");
    let gather = GpuGather::new(&engine, &setup.counts)
        .expect("gather kernel")
        .expect("a scene with [interaction] has a gather");
    assert_eq!(gather.gather(), Gather::Interaction);
    gather.run(1).expect("gather runs");
    let out = gather.output().expect("readback");
    let particles: Vec<Particle> = engine.read(Buffer::Particles).expect("particles");
    let cells: Vec<[i32; 4]> = engine.read(Buffer::GridCells).expect("cells");
    let starts: Vec<u32> = engine.read(Buffer::GridStarts).expect("starts");
    let ids: Vec<u32> = engine.read(Buffer::GridIds).expect("ids");
    let params: InteractionParams = engine.read_one(Buffer::Interaction).expect("params");
    let n = scene.particle_count();
    let mut pairs = 0;
    for i in 0..n {
        let me = particles[i].position;
        let mut sum = [0f32; 3];
        for k in 0..27i32 {
            let c = [
                cells[i][0] + k % 3 - 1,
                cells[i][1] + (k / 3) % 3 - 1,
                cells[i][2] + k / 9 - 1,
            ];
            let s = slot_of(c, params.slots - 1) as usize;
            for &j in &ids[starts[s] as usize..starts[s + 1] as usize] {
                let j = j as usize;
                if j != i && cells[j][..3] == c {
                    pairs += 1;
                    for d in 0..3 {
                        sum[d] += particles[j].position[d] - me[d];
                    }
                }
            }
        }
        let want = [sum[0], sum[1], sum[2], 0.0];
        assert_eq!(
            out[i].map(f32::to_bits),
            want.map(f32::to_bits),
            "particle {i}: {:?} against {want:?}",
            out[i]
        );
    }
    assert!(
        pairs > n,
        "the column's particles have neighbours ({pairs} pairs)"
    );
}

#[test]
fn cpu_copy_copies_and_reads_what_it_folds() {
    for (s, layout) in LAYOUTS.into_iter().enumerate() {
        let n = N as usize;
        let input = pattern(layout.reads as usize * n, 7 + s as u32);
        let mut out = vec![[0u32; 4]; layout.writes as usize * n];
        copy_into(layout, n, &input, &mut out, 0);
        assert!(
            out == expected_copy(layout, n, &input),
            "{layout:?}: the copy differs from its input"
        );
        // With the mask set, the reads past the writes are xor-ed into written element
        // k % writes: the copy reads them.
        copy_into(layout, n, &input, &mut out, !0);
        let (r, w) = (layout.reads as usize, layout.writes as usize);
        let mut want = expected_copy(layout, n, &input);
        for e in w..r {
            for i in 0..n {
                for l in 0..4 {
                    want[(e % w) * n + i][l] ^= input[e * n + i][l];
                }
            }
        }
        assert!(out == want, "{layout:?}: the folded reads");
    }
}

#[test]
fn cpu_ceilings_measure_the_bytes_they_say() {
    let t = Traffic {
        particle_read: 48,
        particle_written: 32,
        spring_read: 96,
    };
    let c = roofline::cpu_copy(1000, t, 1);
    assert_eq!(c.bytes_per_step, (48.0 + 32.0) * 1000.0);
    assert!(c.secs_per_step > 0.0 && c.gbps > 0.0 && c.gbps.is_finite());
    let setup = lower(&scene("cloth.toml"));
    let g = roofline::cpu_gather_springs(&setup, 1);
    assert_eq!(
        g.bytes_per_step,
        motes::plan::Pass::Term(Terms::SPRINGS)
            .traffic()
            .bytes(&setup.counts) as f64
    );
    assert!(g.gbps > 0.0 && g.gbps.is_finite());
}

/// The percentage a ceiling line ends with: "... this step at 41% of ...".
fn fraction(line: &str) -> f64 {
    let after = line.split("this step at ").nth(1).expect("a fraction");
    after.split('%').next().unwrap().parse().expect("a number")
}

#[test]
fn bench_prints_each_engines_ceilings() {
    let path = format!("{}/examples/scenes/cloth.toml", env!("CARGO_MANIFEST_DIR"));
    let cores = format!("all {} cores", rayon::current_num_threads());
    // The CPU alone, without a GPU.
    let (ok, out, err) = motes(&[
        "bench",
        &path,
        "--steps",
        "2",
        "--warmup",
        "1",
        "--backend",
        "cpu",
    ]);
    assert!(ok, "{err}");
    let copy: Vec<&str> = out
        .lines()
        .filter(|l| l.trim_start().starts_with("ceiling: copy of"))
        .collect();
    assert_eq!(copy.len(), 1, "{out}");
    assert!(
        copy[0].contains(&format!("of a copy over {cores}")),
        "{out}"
    );
    let gather: Vec<&str> = out
        .lines()
        .filter(|l| l.trim_start().starts_with("ceiling: gather of"))
        .collect();
    assert_eq!(gather.len(), 1, "the cloth has springs: {out}");
    assert!(gather[0].contains("CSR rows"), "{out}");
    for l in copy.iter().chain(&gather) {
        let f = fraction(l);
        assert!(f > 0.0 && f.is_finite(), "{l}");
    }
    if common::gpu_context().is_none() {
        return;
    }
    let (ok, out, err) = motes(&["bench", &path, "--steps", "2", "--warmup", "1", "--profile"]);
    assert!(ok, "{err}");
    let gpu = out.split("  gpu: ").nth(1).expect("a gpu line");
    let cpu = out.split("  gpu: ").next().unwrap();
    assert!(cpu.contains(&format!("of a copy over {cores}")), "{out}");
    assert!(
        gpu.lines()
            .any(|l| l.contains("ceiling: copy of") && l.contains("of this adapter's copy speed")),
        "{out}"
    );
    assert!(
        gpu.lines().any(|l| l.contains("ceiling: gather of")
            && l.contains("of this adapter's gather over springs (CSR rows)")),
        "{out}"
    );
    // --profile: every kernel row of both engines has its fraction of the copy, but the CPU's
    // check_finite after a fused kernel that checked (it reads that kernel's finding) and the
    // GPU's kernels the traffic model counts no bytes for (the gate, the deferred list's
    // arguments and the kernel over a varying number of deferred particles).
    for profile in out.split("  profile of ").skip(1) {
        let cpu = profile.starts_with("cpu ");
        let rows: Vec<&str> = profile
            .lines()
            .skip(1)
            .take_while(|l| l.starts_with("    ") && !l.contains("ceiling:"))
            .collect();
        assert!(rows.len() >= 2, "{profile}");
        for row in rows {
            let name = row.split_whitespace().next().unwrap_or("");
            let uncounted = if cpu {
                name == "check_finite"
            } else {
                name == "gate" || name == "defer_args" || name.ends_with("_deferred")
            };
            if uncounted {
                assert!(!row.contains("GB/s"), "{row}");
                continue;
            }
            assert!(row.contains("GB/s") && row.contains("% of copy"), "{row}");
        }
    }
}
