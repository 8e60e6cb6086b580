//! `sef backends`: the backends compiled in, and whether each finds a device.

use sef::Backend;

/// Prints one line per compiled backend as it is checked.
pub fn run() -> sef::Result<()> {
    for b in Backend::compiled() {
        // A one-element reduction proves the device works.
        let status = match b.device() {
            Ok(d) => {
                match std::panic::catch_unwind(|| burn::tensor::Tensor::<1>::ones([1], &d).sum().into_scalar::<f32>()) {
                    Ok(_) => format!("ok ({d:?})"),
                    Err(_) => "compiled in, but no usable device found".to_string(),
                }
            }
            Err(e) => e.to_string(),
        };
        outln!("{b}: {status}")?;
    }
    Ok(())
}
