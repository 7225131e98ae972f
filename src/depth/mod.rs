//! Depth processing (being written).
