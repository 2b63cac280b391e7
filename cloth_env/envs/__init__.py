"""Gymnasium environments. ``task`` holds the array-level task shared by single and vector envs."""

from .cloth_drag import ClothDragEnv
from .task import TaskConfig

__all__ = ["ClothDragEnv", "TaskConfig"]
