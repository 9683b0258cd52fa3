//! vfa
