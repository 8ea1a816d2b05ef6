//! Open-X-Embodiment dataset profiles and mixtures (placeholder, being written).
