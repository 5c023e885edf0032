"""Semantic labels: SemanticKITTI's classes and their colours, and what the mapper needs to learn them."""

from nfslam.semantics.classes import NUM_CLASSES, class_colors, class_names, to_train_ids

__all__ = ["NUM_CLASSES", "class_colors", "class_names", "to_train_ids"]
