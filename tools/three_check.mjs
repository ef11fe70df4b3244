// Skinned positions of a .glb as three.js computes them, for checking skincli's glTF
// export against an independent implementation (GLTFLoader, AnimationMixer,
// SkinnedMesh.applyBoneTransform). Needs Node and three.js:
//
//   mkdir -p /tmp/three && cd /tmp/three && npm install three@0.170.0
//   cp tools/three_check.mjs /tmp/three/    # ES modules find 'three' beside the script
//   node /tmp/three/three_check.mjs out.glb 0,0.5,0.9 three.json
//
// writes {meshes, animations, frames: [[x, y, z, ...] per time]} of the first clip at those
// times (seconds, within the clip: the mixer loops past its end), every skinned mesh's
// vertices in world space one after the other. Textures are dropped before parsing (Node
// decodes no images); geometry, skins and clips are untouched.
import fs from 'fs';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
const [,, glbPath, timesText, outPath] = process.argv;
const bytes = fs.readFileSync(glbPath);
const jsonLength = bytes.readUInt32LE(12);
const json = JSON.parse(bytes.subarray(20, 20 + jsonLength).toString('utf8'));
delete json.textures; delete json.images; delete json.samplers;
for (const m of json.materials || []) { if (m.pbrMetallicRoughness) delete m.pbrMetallicRoughness.baseColorTexture; delete m.normalTexture; delete m.emissiveTexture; delete m.occlusionTexture; }
let text = JSON.stringify(json); while (Buffer.byteLength(text) % 4) text += ' ';
const jsonChunk = Buffer.from(text, 'utf8');
const rest = bytes.subarray(20 + jsonLength);
const header = Buffer.alloc(20);
header.writeUInt32LE(0x46546C67, 0); header.writeUInt32LE(2, 4);
header.writeUInt32LE(20 + jsonChunk.length + rest.length, 8);
header.writeUInt32LE(jsonChunk.length, 12); header.writeUInt32LE(0x4E4F534A, 16);
const glb = Buffer.concat([header, jsonChunk, rest]);
const arrayBuffer = glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.length);
new GLTFLoader().parse(arrayBuffer, '', (gltf) => {
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isSkinnedMesh) meshes.push(o); });
  const mixer = new THREE.AnimationMixer(gltf.scene);
  mixer.clipAction(gltf.animations[0]).play();
  const frames = [];
  for (const t of timesText.split(',').map(Number)) {
    mixer.setTime(t);
    gltf.scene.updateMatrixWorld(true);
    const out = [];
    for (const mesh of meshes) {
      mesh.skeleton.update();
      const position = mesh.geometry.attributes.position, v = new THREE.Vector3();
      for (let i = 0; i < position.count; i++) {
        v.fromBufferAttribute(position, i); mesh.applyBoneTransform(i, v);
        v.applyMatrix4(mesh.matrixWorld);  // applyBoneTransform answers in the mesh's own space
        out.push(v.x, v.y, v.z);
      }
    }
    frames.push(out);
  }
  fs.writeFileSync(outPath, JSON.stringify({meshes: meshes.length, animations: gltf.animations.map(a => a.name), frames}));
}, (e) => { console.error(e); process.exit(1); });
