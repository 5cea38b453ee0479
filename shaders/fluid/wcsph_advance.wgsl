// wcsph's density advanced by a sub-step (engine::cpu::terms::fluid::wcsph_advance):
// rho += dt D, and its Tait pressure.

fn advanced_density(i: u32) -> vec2<f32> {
    let rho = density[i].x + params.dt * density_rate[i];
    return vec2<f32>(rho, tait_pressure(rho));
}
