//! A trained network as a checkpoint holds it: the network, its target copy and its optimizer,
//! stored as `{name}.*`, `{name}_target.*` and `{name}_opt.*`.

use super::{Adam, Mlp};
use anyhow::Result;
use candle_core::{Device, Tensor};
use std::collections::HashMap;

/// The tensors of network `net`, its target and its optimizer under `name`.
pub fn trio_tensors(name: &str, net: &Mlp, target: &Mlp, opt: &Adam) -> Result<Vec<(String, Tensor)>> {
    let mut out = net.tensors(name);
    out.extend(target.tensors(&format!("{name}_target")));
    out.extend(opt.tensors(&format!("{name}_opt"))?);
    Ok(out)
}

/// Load what [`trio_tensors`] saved (the optimizer only `with_optimizer`); errors name `source`
/// and the tensor.
pub fn load_trio(
    name: &str,
    (net, target, opt): (&Mlp, &Mlp, &mut Adam),
    map: &HashMap<String, Tensor>,
    source: &str,
    with_optimizer: bool,
) -> Result<()> {
    net.load(name, map, source)?;
    target.load(&format!("{name}_target"), map, source)?;
    if with_optimizer {
        opt.load(&format!("{name}_opt"), map, source)?;
    }
    Ok(())
}

/// A counter as a checkpoint tensor (f64: exact below 2^53).
pub fn counter_tensor(n: u64) -> Result<Tensor> {
    Ok(Tensor::from_slice(&[n as f64], 1, &Device::Cpu)?)
}

/// The counter saved under `key`, if the checkpoint has one.
pub fn read_counter(map: &HashMap<String, Tensor>, key: &str) -> Result<Option<u64>> {
    map.get(key).map(|t| Ok(t.to_vec1::<f64>()?[0] as u64)).transpose()
}
