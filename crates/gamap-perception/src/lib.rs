//! gamap's perception: the target's attributes — curated, or asked of an LLM, with their prompts
//! and cache (`attributes`) —, the model registry and `gamap models fetch` (`models`), and CLIP
//! on ONNX Runtime, the patch pyramid, Grad-CAM and the scorers (`perception`). It needs only the
//! task's vocabulary: the privileged oracle scorer reads ground truth through `task::truth`.

pub mod attributes;
pub mod models;
pub mod perception;
