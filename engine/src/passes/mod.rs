//! Passes: GPU stages recorded from kernels. Each records into a `Recorder`; none submits
//! inside a frame.
pub mod albedo;
pub mod color_reg;
pub mod deform;
pub mod deform_bwd;
pub mod deform_tri;
pub mod face;
pub mod laplacian;
pub mod loss;
pub mod lpips;
pub mod lpips_weights;
pub mod part_mask;
pub mod render;
pub mod render_bwd;
pub mod seam;
pub mod skin;
pub mod sort;

use crate::device::{Buffer, Recorder, Texels};
use crate::Result;

/// Records `add_vectors`: `out = a + b` over the first `n` floats of buffers `a`, `b` and `out`
/// (`out` may be `a`), four an invocation; on a CPU device the texel variant (each input's four
/// one vec4 texel, which pays on Mesa 25 too, as `adam_step`'s).
pub fn record_add_vectors(rec: &mut Recorder, a: &Buffer, b: &Buffer, out: &Buffer, n: u64) -> Result<()> {
    let push = persona_kernels::AddVectorsPush { a: a.gpu(), b: b.gpu(), out_: out.gpu(), n: n as u32, _pad: 0 };
    let texels = [Texels::vec4s(a), Texels::vec4s(b)];
    rec.dispatch_vec4_texels_spec(&persona_kernels::ADD_VECTORS_TEXELS, &push, &Default::default(), &texels, true, n)
}

/// Records `activate_fwd`: `out = exp(raw)` (`mode` 0) or `sigmoid(raw)` (1) over the first `n`
/// floats, four an invocation (vec4 texels on a CPU device, as `record_add_vectors`).
pub fn record_activate(rec: &mut Recorder, raw: &Buffer, out: &Buffer, n: u64, mode: u32) -> Result<()> {
    let push = persona_kernels::ActivateFwdPush { raw: raw.gpu(), out_: out.gpu(), n: n as u32, mode };
    rec.dispatch_vec4_texels_spec(&persona_kernels::ACTIVATE_FWD_TEXELS, &push, &Default::default(), &[Texels::vec4s(raw)], true, n)
}

/// Records `activate_bwd`: `v_raw = v_out * act'` from the activated values, over the first
/// `n` floats (as `record_activate`).
pub fn record_activate_bwd(rec: &mut Recorder, activated: &Buffer, v_out: &Buffer, v_raw: &Buffer, n: u64, mode: u32) -> Result<()> {
    let push = persona_kernels::ActivateBwdPush { activated: activated.gpu(), v_out: v_out.gpu(), v_raw: v_raw.gpu(), n: n as u32, mode };
    let texels = [Texels::vec4s(activated), Texels::vec4s(v_out)];
    rec.dispatch_vec4_texels_spec(&persona_kernels::ACTIVATE_BWD_TEXELS, &push, &Default::default(), &texels, true, n)
}
