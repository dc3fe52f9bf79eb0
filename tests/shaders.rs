//! Every WGSL pipeline source parses and validates with naga, without a GPU.

#[test]
fn all_shaders_validate() {
    for (name, source) in sylva::render::shader_sources() {
        let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&source)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

#[test]
fn the_bench_calibration_shader_validates() {
    let source = sylva::bench::CALIBRATION_WGSL;
    let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("calibration.wgsl: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("calibration.wgsl: {e:?}"));
}
