//! CLIP's tokenizer: the model's `tokenizer.json` (BPE) plus open_clip's sequence assembly.

use std::path::{Path, PathBuf};

use crate::perception::clip::ModelError;

/// open_clip's start-of-text token.
pub const START_TOKEN: &str = "<|startoftext|>";
/// open_clip's end-of-text token.
pub const END_TOKEN: &str = "<|endoftext|>";

/// Turns phrases into fixed-length id sequences exactly as `open_clip.tokenize` does.
#[derive(Clone)]
pub struct ClipTokenizer {
    inner: tokenizers::Tokenizer,
    path: PathBuf,
    start: u32,
    end: u32,
    context_length: usize,
}

impl std::fmt::Debug for ClipTokenizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipTokenizer")
            .field("path", &self.path)
            .field("context_length", &self.context_length)
            .finish_non_exhaustive()
    }
}

impl ClipTokenizer {
    /// Loads a `tokenizer.json` whose vocabulary has CLIP's start and end tokens.
    pub fn load(path: &Path, context_length: usize) -> Result<Self, ModelError> {
        let bad = |message: String| ModelError::Tokenizer {
            path: path.to_path_buf(),
            message,
        };
        let inner = tokenizers::Tokenizer::from_file(path).map_err(|e| bad(e.to_string()))?;
        let id = |token: &str| {
            inner
                .token_to_id(token)
                .ok_or_else(|| bad(format!("its vocabulary has no {token} token")))
        };
        let (start, end) = (id(START_TOKEN)?, id(END_TOKEN)?);
        Ok(Self {
            inner,
            path: path.to_path_buf(),
            start,
            end,
            context_length,
        })
    }

    /// Sequence length of every encoding.
    pub fn context_length(&self) -> usize {
        self.context_length
    }

    /// `[start, ids…, end, 0…]` of `context_length`. A phrase too long is cut and its last
    /// kept id replaced by the end token, as open_clip does.
    pub fn encode(&self, phrase: &str) -> Result<Vec<u32>, ModelError> {
        let encoding = self
            .inner
            .encode(phrase, false)
            .map_err(|e| ModelError::Tokenizer {
                path: self.path.clone(),
                message: format!("cannot encode {phrase:?}: {e}"),
            })?;
        let mut ids = Vec::with_capacity(self.context_length);
        ids.push(self.start);
        ids.extend_from_slice(encoding.get_ids());
        ids.push(self.end);
        if ids.len() > self.context_length {
            ids.truncate(self.context_length);
            ids[self.context_length - 1] = self.end;
        }
        ids.resize(self.context_length, 0);
        Ok(ids)
    }

    /// Number of non-padding ids in an encoding (the attention mask's ones).
    pub fn real_len(&self, ids: &[u32]) -> usize {
        ids.iter()
            .position(|&t| t == self.end)
            .map_or(ids.len(), |i| i + 1)
    }
}
