"""The conventions every module of skincli follows, stated once.

- Quaternions are stored as (x, y, z, w), the order of glTF, three.js, ozz-animation
  and scipy, so readers of those formats copy components without shuffling. Rotations
  are unit quaternions; q and -q are the same rotation.
- Vectors are column vectors: a transform acts as ``p' = M @ p`` and composition reads
  right to left, ``G_j = G_parent(j) @ L_j``. 4x4 matrices are row-major numpy arrays
  whose last row is (0, 0, 0, 1); the translation is ``M[:3, 3]``.
- A rigid transform is (t, q): ``p' = t + q ⊗ p``. With scale s (a per-axis 3-vector,
  applied first) it is ``p' = t + q ⊗ (s * p)``, i.e. M = T R S as in glTF.
- Space is right-handed, Y up, +Z forward (glTF's axes); lengths in the file's units
  (the bundled cat is about 0.5 long); time in seconds; angles in radians inside the
  library (BVH's degrees are converted in its reader).
- Texture coordinates follow OBJ/OpenGL: v = 0 is the bottom row of the image, while
  texture arrays keep the image's top row first. glTF's v (0 at the top) is flipped in
  its reader and writer.
- A skeleton's joints are in topological order: ``parents[j] < j``, roots have -1.
  Readers that meet another order reorder once, at load time.
- Arrays are float64 unless stated; shapes are written (F, J, 4): F frames or times,
  J joints, B bones (the joints a skin binds to), V vertices, K influences per vertex.
"""
