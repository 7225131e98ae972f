//! Reading and writing outside data: PLY, OBJ, 16-bit depth PNG, the session
//! folder.
