//! URDF export and import (placeholder while in progress).
