//! Optimal-control transcription and SQP (no spacecraft knowledge).
