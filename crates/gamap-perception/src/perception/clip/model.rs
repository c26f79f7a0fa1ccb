//! A loaded CLIP model: its ONNX sessions, tokenizer, preprocessor and text-embedding cache.

use std::borrow::Cow;
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use ort::session::{Session, SessionInputValue};
use ort::value::{Outlet, TensorElementType, TensorRef};

use crate::perception::Precision;
use crate::perception::clip::manifest::{Manifest, dir_name, required};
use crate::perception::clip::{ClipTokenizer, ModelError};
use crate::perception::preprocess::ClipPreprocessor;
use crate::perception::runtime;

/// Turns a model spec from the config (`[perception] model`) into a model directory: a path to
/// a directory with a `model.toml`, a shipped model's name (`sim-clip`, [`shipped_model_dir`]), or a
/// registry name (`clip-vit-b32`) resolved to its
/// download folder by [`crate::models::resolve_model_dir`].
pub fn resolve_model_dir(spec: &str) -> Result<PathBuf, ModelError> {
    let dir = PathBuf::from(spec);
    if !dir.is_dir() {
        if let Some(shipped) = shipped_model_dir(spec) {
            return Ok(shipped);
        }
        return crate::models::resolve_model_dir(spec)
            .map_err(|e| ModelError::Unresolved(e.to_string()));
    }
    if dir.join(super::MANIFEST_FILE).is_file() {
        return Ok(dir);
    }
    Err(ModelError::MissingFile {
        path: dir.join(super::MANIFEST_FILE),
        name: dir_name(&dir),
    })
}

/// A model shipped in the repository's `models/` folder (`sim-clip`), by name: found under the
/// working directory's `models/`, else under the source tree gamap was built from, so the
/// built-in default works from any folder of a checkout.
fn shipped_model_dir(name: &str) -> Option<PathBuf> {
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return None;
    }
    [
        PathBuf::from("models"),
        gamap_task::checkout_dir().join("models"),
    ]
    .into_iter()
    .map(|root| root.join(name))
    .find(|dir| dir.join(super::MANIFEST_FILE).is_file())
}

/// One ONNX session and what the loader learnt about it.
struct Graph {
    path: PathBuf,
    /// `Session::run` needs `&mut`, and ONNX Runtime parallelises inside a run: one run at a time.
    session: Mutex<Session>,
    /// The batch size when the graph fixes it (runs are then chunked and padded).
    fixed_batch: Option<usize>,
}

/// An expected graph input or output.
struct Expect<'a> {
    /// Where the name comes from in `model.toml`, e.g. `[image] input`.
    field: &'a str,
    name: &'a str,
    types: &'a [TensorElementType],
    /// Expected dimensions; `None` accepts any size.
    dims: &'a [Option<usize>],
    /// The expected shape for messages, e.g. `[N, 3, 224, 224]`.
    shape: &'a str,
}

fn names(outlets: &[Outlet]) -> String {
    outlets
        .iter()
        .map(|o| format!("'{}'", o.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Finds and checks one input or output; returns its element type and shape (−1 = dynamic).
fn check(
    path: &Path,
    kind: &str,
    outlets: &[Outlet],
    e: &Expect<'_>,
) -> Result<(TensorElementType, Vec<i64>), ModelError> {
    let mismatch = |message: String| ModelError::Mismatch {
        path: path.to_path_buf(),
        message,
    };
    let outlet = outlets.iter().find(|o| o.name() == e.name).ok_or_else(|| {
        mismatch(format!(
            "model.toml {} is '{}' but the graph's {kind}s are {}",
            e.field,
            e.name,
            names(outlets)
        ))
    })?;
    let ty = outlet
        .dtype()
        .tensor_type()
        .ok_or_else(|| mismatch(format!("{kind} '{}' is not a tensor", e.name)))?;
    if !e.types.contains(&ty) {
        return Err(mismatch(format!(
            "{kind} '{}' holds {ty:?} but {:?} is expected",
            e.name, e.types
        )));
    }
    let shape: Vec<i64> = outlet
        .dtype()
        .tensor_shape()
        .map(|s| s.to_vec())
        .unwrap_or_default();
    let fits = shape.len() == e.dims.len()
        && shape
            .iter()
            .zip(e.dims)
            .all(|(&d, want)| d < 0 || want.is_none_or(|w| d as usize == w));
    if !fits {
        return Err(mismatch(format!(
            "{kind} '{}' has shape {shape:?} but model.toml implies {}",
            e.name, e.shape
        )));
    }
    Ok((ty, shape))
}

/// Every graph input must be one the loader feeds.
fn check_all_fed(
    path: &Path,
    session: &Session,
    fed: &[&str],
    hint: &str,
) -> Result<(), ModelError> {
    if let Some(extra) = session.inputs().iter().find(|o| !fed.contains(&o.name())) {
        return Err(ModelError::Mismatch {
            path: path.to_path_buf(),
            message: format!(
                "the graph needs input '{}', which model.toml does not name ({hint})",
                extra.name()
            ),
        });
    }
    Ok(())
}

fn open_session(path: &Path, threads: usize) -> Result<Session, ModelError> {
    let env = runtime::environment()?;
    let onnx = |e: String| ModelError::Onnx {
        path: path.to_path_buf(),
        message: e,
    };
    Session::builder(env)
        .map_err(|e| onnx(e.to_string()))?
        .with_intra_threads(threads.max(1))
        .map_err(|e| onnx(e.to_string()))?
        .with_inter_threads(1)
        .map_err(|e| onnx(e.to_string()))?
        .commit_from_file(path)
        .map_err(|e| onnx(e.to_string()))
}

/// Which integer type the text graph takes its ids (and mask) in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum IdType {
    I64,
    I32,
}

/// Cosines and Grad-CAM relevance for N images against C texts.
#[derive(Clone, Debug, PartialEq)]
pub struct GradCam {
    /// N.
    pub images: usize,
    /// C.
    pub channels: usize,
    /// G: the relevance grid is G × G.
    pub grid: usize,
    /// `cosine[n * C + c]`.
    pub cosine: Vec<f32>,
    /// `relevance[((n * C + c) * G + i) * G + j]`, row i, column j of the grid.
    pub relevance: Vec<f32>,
}

/// A CLIP model, ready to embed images and texts. Cheap to share: wrap it in an `Arc` (see
/// [`ClipModel::shared`]).
pub struct ClipModel {
    dir: PathBuf,
    manifest: Manifest,
    tokenizer: ClipTokenizer,
    preprocessor: ClipPreprocessor,
    image: Graph,
    text: Graph,
    ids: IdType,
    gradient: Option<Graph>,
    /// L2-normalised text embeddings by phrase, kept for the process: attribute sets repeat
    /// across episodes.
    text_cache: Mutex<HashMap<String, Arc<[f32]>>>,
    /// The image embeddings of the last few frames' pyramids: the map scorer and the zero-shot
    /// detector cut the same frame into the same patches, and episodes run side by side share
    /// the model, so a handful of entries turns the second encoding into a lookup.
    pyramid_cache: Mutex<VecDeque<PyramidEntry>>,
}

/// One frame's pyramid embeddings, keyed by the exact frame bytes and the level count.
struct PyramidEntry {
    rgb: Vec<u8>,
    width: usize,
    height: usize,
    levels: usize,
    embeddings: Arc<[f32]>,
}

/// Frames whose pyramid embeddings are kept.
const PYRAMID_CACHE_FRAMES: usize = 4;

impl std::fmt::Debug for ClipModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipModel")
            .field("dir", &self.dir)
            .field("name", &self.manifest.name)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Loaded models by (directory, threads, precision).
type ModelCache = HashMap<(PathBuf, usize, Precision), Arc<ClipModel>>;
static SHARED: OnceLock<Mutex<ModelCache>> = OnceLock::new();

impl ClipModel {
    /// The process-wide instance of the model in `dir` with `threads` ONNX Runtime threads,
    /// loaded on first use; later calls (other scorers, episodes, threads) share it.
    pub fn shared(
        dir: &Path,
        threads: usize,
        precision: Precision,
    ) -> Result<Arc<Self>, ModelError> {
        let key = (
            dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf()),
            threads,
            precision,
        );
        let mut models = lock(SHARED.get_or_init(Default::default));
        if let Some(m) = models.get(&key) {
            return Ok(m.clone());
        }
        let model = Arc::new(Self::load(dir, threads, precision)?);
        models.insert(key, model.clone());
        Ok(model)
    }

    /// Loads the model in `dir` (its float32 or `[int8]` encoders), checking `model.toml`
    /// against the graphs.
    pub fn load(dir: &Path, threads: usize, precision: Precision) -> Result<Self, ModelError> {
        let manifest = Manifest::load(dir)?;
        let (image_file, text_file) = match (precision, &manifest.int8) {
            (Precision::Fp32, _) => (&manifest.image.file, &manifest.text.file),
            (Precision::Int8, Some(q)) => (
                &q.image_file,
                q.text_file.as_ref().unwrap_or(&manifest.text.file),
            ),
            (Precision::Int8, None) => {
                return Err(ModelError::NoInt8 {
                    name: manifest.name.clone(),
                });
            }
        };
        let image_path = required(dir, image_file)?;
        let text_path = required(dir, text_file)?;
        let tokenizer_path = required(dir, &manifest.text.tokenizer)?;
        let gradient_path = manifest
            .gradient
            .as_ref()
            .map(|g| required(dir, &g.file))
            .transpose()?;
        let tokenizer = ClipTokenizer::load(&tokenizer_path, manifest.text.context_length)?;
        let (s, d, ctx) = (
            manifest.image.size,
            manifest.embedding_dim,
            manifest.text.context_length,
        );
        let f32s = [TensorElementType::Float32];
        let ints = [TensorElementType::Int64, TensorElementType::Int32];
        let image_shape = format!("[N, 3, {s}, {s}]");
        let embed_shape = format!("[N, {d}]");

        let image_session = open_session(&image_path, threads)?;
        let (_, shape) = check(
            &image_path,
            "input",
            image_session.inputs(),
            &Expect {
                field: "[image] input",
                name: &manifest.image.input,
                types: &f32s,
                dims: &[None, Some(3), Some(s), Some(s)],
                shape: &image_shape,
            },
        )?;
        let fixed_batch = (shape[0] > 0).then_some(shape[0] as usize);
        check(
            &image_path,
            "output",
            image_session.outputs(),
            &Expect {
                field: "[image] output",
                name: &manifest.image.output,
                types: &f32s,
                dims: &[None, Some(d)],
                shape: &embed_shape,
            },
        )?;
        check_all_fed(
            &image_path,
            &image_session,
            &[&manifest.image.input],
            "[image] input",
        )?;

        let text_session = open_session(&text_path, threads)?;
        let ids_shape = format!("[N, {ctx}]");
        let (ids_ty, shape) = check(
            &text_path,
            "input",
            text_session.inputs(),
            &Expect {
                field: "[text] input",
                name: &manifest.text.input,
                types: &ints,
                dims: &[None, Some(ctx)],
                shape: &ids_shape,
            },
        )?;
        let text_batch = (shape[0] > 0).then_some(shape[0] as usize);
        let mut fed = vec![manifest.text.input.as_str()];
        if let Some(mask) = &manifest.text.attention_mask {
            check(
                &text_path,
                "input",
                text_session.inputs(),
                &Expect {
                    field: "[text] attention_mask",
                    name: mask,
                    types: &[ids_ty],
                    dims: &[None, Some(ctx)],
                    shape: &ids_shape,
                },
            )?;
            fed.push(mask);
        }
        check(
            &text_path,
            "output",
            text_session.outputs(),
            &Expect {
                field: "[text] output",
                name: &manifest.text.output,
                types: &f32s,
                dims: &[None, Some(d)],
                shape: &embed_shape,
            },
        )?;
        check_all_fed(
            &text_path,
            &text_session,
            &fed,
            "add `attention_mask = \"NAME\"` to [text] if it is the mask",
        )?;

        let gradient = match (&manifest.gradient, gradient_path) {
            (Some(g), Some(path)) => {
                let session = open_session(&path, threads)?;
                let grid = g.grid;
                check(
                    &path,
                    "input",
                    session.inputs(),
                    &Expect {
                        field: "[gradient] image_input",
                        name: &g.image_input,
                        types: &f32s,
                        dims: &[None, Some(3), Some(s), Some(s)],
                        shape: &image_shape,
                    },
                )?;
                check(
                    &path,
                    "input",
                    session.inputs(),
                    &Expect {
                        field: "[gradient] text_input",
                        name: &g.text_input,
                        types: &f32s,
                        dims: &[None, Some(d)],
                        shape: &format!("[C, {d}]"),
                    },
                )?;
                check(
                    &path,
                    "output",
                    session.outputs(),
                    &Expect {
                        field: "[gradient] cosine_output",
                        name: &g.cosine_output,
                        types: &f32s,
                        dims: &[None, None],
                        shape: "[N, C]",
                    },
                )?;
                check(
                    &path,
                    "output",
                    session.outputs(),
                    &Expect {
                        field: "[gradient] relevance_output",
                        name: &g.relevance_output,
                        types: &f32s,
                        dims: &[None, None, Some(grid), Some(grid)],
                        shape: &format!("[N, C, {grid}, {grid}]"),
                    },
                )?;
                check_all_fed(
                    &path,
                    &session,
                    &[&g.image_input, &g.text_input],
                    "[gradient] image_input and text_input",
                )?;
                Some(Graph {
                    path,
                    session: Mutex::new(session),
                    fixed_batch: None,
                })
            }
            _ => None,
        };

        let preprocessor = ClipPreprocessor::new(s, manifest.image.mean, manifest.image.std);
        Ok(Self {
            dir: dir.to_path_buf(),
            tokenizer,
            preprocessor,
            image: Graph {
                path: image_path,
                session: Mutex::new(image_session),
                fixed_batch,
            },
            text: Graph {
                path: text_path,
                session: Mutex::new(text_session),
                fixed_batch: text_batch,
            },
            ids: if ids_ty == TensorElementType::Int32 {
                IdType::I32
            } else {
                IdType::I64
            },
            gradient,
            manifest,
            text_cache: Mutex::new(HashMap::new()),
            pyramid_cache: Mutex::new(VecDeque::new()),
        })
    }

    /// The model directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The model's `model.toml`.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        &self.manifest.name
    }

    /// Width of the embedding space.
    pub fn embedding_dim(&self) -> usize {
        self.manifest.embedding_dim
    }

    /// The image preprocessing this model expects.
    pub fn preprocessor(&self) -> &ClipPreprocessor {
        &self.preprocessor
    }

    /// The model's tokenizer.
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }

    /// Whether the model has a Grad-CAM graph.
    pub fn has_gradient(&self) -> bool {
        self.gradient.is_some()
    }

    fn onnx(path: &Path, e: impl std::fmt::Display) -> ModelError {
        ModelError::Onnx {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    /// Checks an output's element count against `n × per_item` values.
    fn take_f32(
        path: &Path,
        outputs: &ort::session::SessionOutputs<'_>,
        name: &str,
        per_item: usize,
        n: usize,
    ) -> Result<Vec<f32>, ModelError> {
        let value = outputs
            .get(name)
            .ok_or_else(|| Self::onnx(path, format!("the run gave no output '{name}'")))?;
        let (shape, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| Self::onnx(path, e))?;
        if data.len() < n * per_item {
            return Err(ModelError::Mismatch {
                path: path.to_path_buf(),
                message: format!(
                    "output '{name}' has shape {shape:?}, not {per_item} values for each of {n} inputs"
                ),
            });
        }
        Ok(data[..n * per_item].to_vec())
    }

    /// The cached raw image embeddings of this frame's `levels`-level pyramid, if it was
    /// encoded recently.
    pub fn cached_pyramid(
        &self,
        rgb: &[u8],
        width: usize,
        height: usize,
        levels: usize,
    ) -> Option<Arc<[f32]>> {
        lock(&self.pyramid_cache)
            .iter()
            .find(|e| (e.width, e.height, e.levels) == (width, height, levels) && e.rgb == rgb)
            .map(|e| e.embeddings.clone())
    }

    /// Forgets every cached pyramid (benchmarks time real encodings).
    pub fn clear_pyramid_cache(&self) {
        lock(&self.pyramid_cache).clear();
    }

    /// Remembers a frame's raw pyramid embeddings (the oldest entry makes room).
    pub fn cache_pyramid(
        &self,
        rgb: &[u8],
        width: usize,
        height: usize,
        levels: usize,
        embeddings: Arc<[f32]>,
    ) {
        let mut cache = lock(&self.pyramid_cache);
        if cache.len() >= PYRAMID_CACHE_FRAMES {
            cache.pop_front();
        }
        cache.push_back(PyramidEntry {
            rgb: rgb.to_vec(),
            width,
            height,
            levels,
            embeddings,
        });
    }

    /// Raw (projected, not normalised) image embeddings `[n, D]` of preprocessed pixels
    /// `[n, 3, S, S]`, in one batch (or in the graph's fixed batch size).
    pub fn encode_pixels(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, ModelError> {
        let s = self.manifest.image.size;
        let per = 3 * s * s;
        let d = self.embedding_dim();
        if pixels.len() != n * per {
            return Err(ModelError::BadRequest(format!(
                "{} floats are not {n} preprocessed {s}×{s} images",
                pixels.len()
            )));
        }
        let chunk = self.image.fixed_batch.unwrap_or(n.max(1));
        let mut out = Vec::with_capacity(n * d);
        let mut session = lock(&self.image.session);
        let mut padded = Vec::new();
        for start in (0..n).step_by(chunk) {
            let m = chunk.min(n - start);
            let mut slice = &pixels[start * per..(start + m) * per];
            if m < chunk {
                // A fixed-batch graph gets zero images to fill the batch.
                padded.clear();
                padded.extend_from_slice(slice);
                padded.resize(chunk * per, 0.0);
                slice = &padded;
            }
            let tensor = TensorRef::from_array_view(([chunk, 3, s, s], slice))
                .map_err(|e| Self::onnx(&self.image.path, e))?;
            let inputs: Vec<(Cow<'_, str>, SessionInputValue<'_>)> = vec![(
                Cow::Borrowed(self.manifest.image.input.as_str()),
                tensor.into(),
            )];
            let outputs = session
                .run(inputs)
                .map_err(|e| Self::onnx(&self.image.path, e))?;
            let emb = Self::take_f32(
                &self.image.path,
                &outputs,
                &self.manifest.image.output,
                d,
                chunk,
            )?;
            out.extend_from_slice(&emb[..m * d]);
        }
        Ok(out)
    }

    /// Raw (projected, not normalised) text embeddings `[n, D]` of phrases, in one batch.
    pub fn encode_phrases(&self, phrases: &[&str]) -> Result<Vec<f32>, ModelError> {
        let ctx = self.manifest.text.context_length;
        let d = self.embedding_dim();
        let n = phrases.len();
        let mut ids = Vec::with_capacity(n * ctx);
        let mut mask = Vec::with_capacity(n * ctx);
        for p in phrases {
            let t = self.tokenizer.encode(p)?;
            let real = self.tokenizer.real_len(&t);
            ids.extend(t.iter().map(|&i| i64::from(i)));
            mask.extend((0..ctx).map(|i| i64::from(i < real)));
        }
        let chunk = self.text.fixed_batch.unwrap_or(n.max(1));
        let mut out = Vec::with_capacity(n * d);
        let mut session = lock(&self.text.session);
        for start in (0..n).step_by(chunk) {
            let m = chunk.min(n - start);
            let mut id_chunk = ids[start * ctx..(start + m) * ctx].to_vec();
            let mut mask_chunk = mask[start * ctx..(start + m) * ctx].to_vec();
            id_chunk.resize(chunk * ctx, 0);
            mask_chunk.resize(chunk * ctx, 0);
            let path = &self.text.path;
            let tensor = |v: Vec<i64>| -> Result<SessionInputValue<'static>, ModelError> {
                Ok(match self.ids {
                    IdType::I64 => ort::value::Tensor::from_array(([chunk, ctx], v))
                        .map_err(|e| Self::onnx(path, e))?
                        .into(),
                    IdType::I32 => ort::value::Tensor::from_array((
                        [chunk, ctx],
                        v.into_iter().map(|x| x as i32).collect::<Vec<i32>>(),
                    ))
                    .map_err(|e| Self::onnx(path, e))?
                    .into(),
                })
            };
            let mut inputs: Vec<(Cow<'_, str>, SessionInputValue<'_>)> = vec![(
                Cow::Borrowed(self.manifest.text.input.as_str()),
                tensor(id_chunk)?,
            )];
            if let Some(name) = &self.manifest.text.attention_mask {
                inputs.push((Cow::Borrowed(name.as_str()), tensor(mask_chunk)?));
            }
            let outputs = session.run(inputs).map_err(|e| Self::onnx(path, e))?;
            let emb = Self::take_f32(path, &outputs, &self.manifest.text.output, d, chunk)?;
            out.extend_from_slice(&emb[..m * d]);
        }
        Ok(out)
    }

    /// L2-normalised text embeddings of phrases, computed once per phrase for the process.
    pub fn text_embeddings(&self, phrases: &[&str]) -> Result<Vec<Arc<[f32]>>, ModelError> {
        let missing: Vec<&str> = {
            let cache = lock(&self.text_cache);
            let mut m: Vec<&str> = phrases
                .iter()
                .copied()
                .filter(|p| !cache.contains_key(*p))
                .collect();
            m.sort_unstable();
            m.dedup();
            m
        };
        if !missing.is_empty() {
            let raw = self.encode_phrases(&missing)?;
            let d = self.embedding_dim();
            let mut cache = lock(&self.text_cache);
            for (p, e) in missing.iter().zip(raw.chunks_exact(d)) {
                cache.insert((*p).to_string(), normalised(e).into());
            }
        }
        let cache = lock(&self.text_cache);
        Ok(phrases
            .iter()
            .map(|p| {
                cache
                    .get(*p)
                    .cloned()
                    .expect("every phrase was just cached")
            })
            .collect())
    }

    /// The Grad-CAM graph on preprocessed pixels `[n, 3, S, S]` against C L2-normalised text
    /// embeddings (all channels in one run).
    pub fn gradcam(
        &self,
        pixels: &[f32],
        n: usize,
        texts: &[&[f32]],
    ) -> Result<GradCam, ModelError> {
        let (Some(graph), Some(g)) = (&self.gradient, &self.manifest.gradient) else {
            return Err(ModelError::NoGradient {
                name: self.manifest.name.clone(),
            });
        };
        let s = self.manifest.image.size;
        let d = self.embedding_dim();
        let c = texts.len();
        if pixels.len() != n * 3 * s * s || c == 0 || texts.iter().any(|t| t.len() != d) {
            return Err(ModelError::BadRequest(format!(
                "the gradient graph needs {n} preprocessed {s}×{s} images and at least one {d}-wide text embedding"
            )));
        }
        let text: Vec<f32> = texts.iter().flat_map(|t| t.iter().copied()).collect();
        let path = &graph.path;
        let image =
            TensorRef::from_array_view(([n, 3, s, s], pixels)).map_err(|e| Self::onnx(path, e))?;
        let text =
            TensorRef::from_array_view(([c, d], &text[..])).map_err(|e| Self::onnx(path, e))?;
        let inputs: Vec<(Cow<'_, str>, SessionInputValue<'_>)> = vec![
            (Cow::Borrowed(g.image_input.as_str()), image.into()),
            (Cow::Borrowed(g.text_input.as_str()), text.into()),
        ];
        let mut session = lock(&graph.session);
        let outputs = session.run(inputs).map_err(|e| Self::onnx(path, e))?;
        let cosine = Self::take_f32(path, &outputs, &g.cosine_output, c, n)?;
        let relevance =
            Self::take_f32(path, &outputs, &g.relevance_output, c * g.grid * g.grid, n)?;
        Ok(GradCam {
            images: n,
            channels: c,
            grid: g.grid,
            cosine,
            relevance,
        })
    }
}

/// `v / ‖v‖` (zeros stay zeros).
pub fn normalised(v: &[f32]) -> Vec<f32> {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 0.0 {
        v.iter().map(|x| x / norm).collect()
    } else {
        v.to_vec()
    }
}
