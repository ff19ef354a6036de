//! Tokenizer for pbrt-v3 files (nom). Filled in by the parser work.
