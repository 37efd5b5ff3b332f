//! Text to CLIP token ids.

use instant_clip_tokenizer::{Token, Tokenizer};

/// The context length of every released CLIP text encoder.
pub const CONTEXT_LENGTH: usize = 77;

/// Id of `<start_of_text>` in the CLIP vocabulary.
pub const START_OF_TEXT: u32 = 49406;

/// Id of `<end_of_text>` in the CLIP vocabulary.
pub const END_OF_TEXT: u32 = 49407;

/// Number of ids in the CLIP vocabulary; a text encoder needs at least this
/// many token embeddings.
pub const VOCAB_SIZE: usize = 49408;

/// Id written after `<end_of_text>` to fill the context.
///
/// The same as OpenAI's `clip.tokenize`. Its value cannot change an
/// embedding: the text encoder's causal mask keeps later positions from
/// reaching the `<end_of_text>` position, which is the one pooled.
pub const PAD: u32 = 0;

/// CLIP's byte-pair tokenizer with the OpenAI vocabulary, producing
/// fixed-length id sequences ready for the text encoder.
pub struct ClipTokenizer {
    inner: Tokenizer,
    context_length: usize,
}

impl ClipTokenizer {
    /// A tokenizer producing `context_length` ids per text.
    ///
    /// Building it parses the bundled vocabulary, so make one and reuse it.
    ///
    /// # Panics
    ///
    /// If `context_length < 2`, which leaves no room for the start and end tokens.
    pub fn new(context_length: usize) -> Self {
        assert!(
            context_length >= 2,
            "a CLIP context holds at least the start and end tokens"
        );
        Self {
            inner: Tokenizer::new(),
            context_length,
        }
    }

    /// Number of ids [`ClipTokenizer::encode`] returns.
    pub fn context_length(&self) -> usize {
        self.context_length
    }

    /// The BPE ids of `text` (lowercased, as CLIP's tokenizer does) without
    /// start, end or padding tokens.
    pub fn encode_raw(&self, text: &str) -> Vec<u32> {
        let mut tokens = Vec::new();
        self.inner.encode(text, &mut tokens);
        tokens.into_iter().map(|t| u32::from(t.to_u16())).collect()
    }

    /// `<start_of_text>`, the ids of `text`, `<end_of_text>`, then [`PAD`] up
    /// to the context length.
    ///
    /// A text too long for the context is cut so that `<end_of_text>` still
    /// ends it, as OpenAI's `clip.tokenize(truncate=True)` and the Hugging
    /// Face tokenizer with truncation do.
    pub fn encode(&self, text: &str) -> Vec<u32> {
        let mut tokens: Vec<Token> = vec![self.inner.start_of_text()];
        self.inner.encode(text, &mut tokens);
        tokens.truncate(self.context_length - 1);
        tokens.push(self.inner.end_of_text());
        let mut ids: Vec<u32> = tokens.into_iter().map(|t| u32::from(t.to_u16())).collect();
        ids.resize(self.context_length, PAD);
        ids
    }
}

impl Default for ClipTokenizer {
    /// A tokenizer with CLIP's context of [`CONTEXT_LENGTH`] ids.
    fn default() -> Self {
        Self::new(CONTEXT_LENGTH)
    }
}

impl std::fmt::Debug for ClipTokenizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipTokenizer")
            .field("context_length", &self.context_length)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_ids_match_the_vocabulary() {
        let t = ClipTokenizer::new(4);
        assert_eq!(u32::from(t.inner.start_of_text().to_u16()), START_OF_TEXT);
        assert_eq!(u32::from(t.inner.end_of_text().to_u16()), END_OF_TEXT);
        assert_eq!(END_OF_TEXT as usize + 1, VOCAB_SIZE);
    }
}
