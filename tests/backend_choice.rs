//! `--backend auto`: a hardware adapter when there is one, else the CPU engine with one line
//! saying which software adapter it passed over. The decision is tested on `AdapterInfo`
//! values for every combination of what a machine can offer.

use motes::engine::gpu::{choose_auto, AutoChoice};
use wgpu::{AdapterInfo, Backend, DeviceType};

fn adapter(name: &str, device_type: DeviceType, backend: Backend) -> AdapterInfo {
    AdapterInfo {
        name: name.into(),
        vendor: 0,
        device: 0,
        device_type,
        device_pci_bus_id: String::new(),
        driver: String::new(),
        driver_info: String::new(),
        backend,
        subgroup_min_size: 4,
        subgroup_max_size: 64,
        transient_saves_memory: None,
        limit_bucket: None,
    }
}

fn lavapipe() -> AdapterInfo {
    adapter(
        "llvmpipe (LLVM 15.0.6, 256 bits)",
        DeviceType::Cpu,
        Backend::Vulkan,
    )
}
fn llvmpipe_gl() -> AdapterInfo {
    adapter(
        "llvmpipe (LLVM 15.0.6, 256 bits)",
        DeviceType::Cpu,
        Backend::Gl,
    )
}
fn discrete(backend: Backend) -> AdapterInfo {
    adapter("NVIDIA H100", DeviceType::DiscreteGpu, backend)
}
fn integrated() -> AdapterInfo {
    adapter("Intel UHD 770", DeviceType::IntegratedGpu, Backend::Vulkan)
}
fn virtual_gpu() -> AdapterInfo {
    adapter("virtio-gpu venus", DeviceType::VirtualGpu, Backend::Vulkan)
}
fn unknown() -> AdapterInfo {
    adapter("mystery", DeviceType::Other, Backend::Gl)
}

fn chosen(adapters: &[AdapterInfo]) -> Option<&AdapterInfo> {
    match choose_auto(adapters) {
        AutoChoice::Gpu(i) => Some(&adapters[i]),
        AutoChoice::Cpu { .. } => None,
    }
}

#[test]
fn hardware_is_chosen_over_software() {
    let list = [lavapipe(), llvmpipe_gl(), integrated()];
    assert_eq!(chosen(&list).unwrap().name, "Intel UHD 770");
    assert_eq!(
        choose_auto(&list).note(),
        None,
        "nothing to say when a GPU is used"
    );
    let list = [llvmpipe_gl(), virtual_gpu()];
    assert_eq!(chosen(&list).unwrap().name, "virtio-gpu venus");
}

#[test]
fn discrete_then_integrated_then_virtual_with_vulkan_before_gl() {
    let list = [
        virtual_gpu(),
        integrated(),
        discrete(Backend::Gl),
        discrete(Backend::Vulkan),
    ];
    let best = chosen(&list).unwrap();
    assert_eq!(
        (best.device_type, best.backend),
        (DeviceType::DiscreteGpu, Backend::Vulkan)
    );
    let list = [virtual_gpu(), integrated()];
    assert_eq!(
        chosen(&list).unwrap().device_type,
        DeviceType::IntegratedGpu
    );
    let list = [discrete(Backend::Gl), lavapipe()];
    assert_eq!(
        chosen(&list).unwrap().backend,
        Backend::Gl,
        "a GL GPU beats Vulkan software"
    );
}

#[test]
fn only_software_adapters_fall_back_to_the_cpu_and_name_them() {
    for list in [
        vec![lavapipe()],
        vec![llvmpipe_gl()],
        vec![lavapipe(), llvmpipe_gl()],
        vec![unknown(), llvmpipe_gl()],
    ] {
        let choice = choose_auto(&list);
        let AutoChoice::Cpu { passed_over } = &choice else {
            panic!("{list:?}: chose a software adapter");
        };
        assert_eq!(passed_over.len(), list.len());
        let note = choice.note().expect("says what it passed over");
        assert!(!note.contains('\n'), "one line: {note}");
        for a in &list {
            assert!(note.contains(&a.name), "{note} names {}", a.name);
            assert!(note.contains(&format!("{:?}", a.backend)), "{note}");
        }
        assert!(
            note.contains("CPU engine") && note.contains("--backend gpu"),
            "{note}"
        );
    }
}

#[test]
fn no_adapter_at_all_falls_back_and_says_so() {
    let choice = choose_auto(&[]);
    assert_eq!(
        choice,
        AutoChoice::Cpu {
            passed_over: vec![]
        }
    );
    let note = choice.note().unwrap();
    assert!(
        note.contains("no GPU adapter") && note.contains("CPU engine"),
        "{note}"
    );
}
