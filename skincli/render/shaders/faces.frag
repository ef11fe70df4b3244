#version 330 core
// Each triangle's index in the whole mesh, plus 1 (0 is the background), in the
// colour's three low bytes, red lowest: an RGBA8 target stores them exactly.
// face_offset: the index of the draw call's first triangle (one call per material group).
uniform int face_offset;
out vec4 frag_color;

void main()
{
    int code = gl_PrimitiveID + face_offset + 1;
    frag_color = vec4(float(code & 255), float((code >> 8) & 255), float((code >> 16) & 255),
                      255.0) / 255.0;
}
