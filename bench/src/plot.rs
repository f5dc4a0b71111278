//! SVG figures (placeholder, being written).
