#version 330 core
// The face pass (skincli.render.gl.Renderer.draw_faces): the mesh's own vertex buffers,
// placed exactly as pyrender's mesh.vert and flat.vert place them (the same expression,
// so the same pixels are covered as in the picture).
layout(location = 0) in vec3 position;
layout(location = INST_M_LOC) in mat4 inst_m;

uniform mat4 M;
uniform mat4 V;
uniform mat4 P;

void main()
{
    gl_Position = P * V * M * inst_m * vec4(position, 1);
}
