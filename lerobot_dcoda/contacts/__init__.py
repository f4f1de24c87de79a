"""tmp"""
from .base import *  # noqa
from . import depth  # noqa
