"""A small ASCII FBX 7.4 file written independently of skincli, for tests: a quad of 4
control points skinned to a two-bone chain (root at the origin, "tip" 1 above it), a
red material, one unskinned triangle on its own node, and a one-second stack that turns
"tip" about Z from 0 to 90 degrees with linear keys. ``fields`` replace parts of it so
that tests can break exactly one thing (a connection, a number, a declared count).
"""

from __future__ import annotations

KTIME_PER_SECOND = 46186158000
IDENTITY = "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1"
UP_ONE = "1,0,0,0,0,1,0,0,0,0,1,0,0,1,0,1"  # column-major: translation (0, 1, 0)
DOWN_ONE = "1,0,0,0,0,1,0,0,0,0,1,0,0,-1,0,1"  # its inverse

QUAD = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 2.0, 0.0), (0.0, 2.0, 0.0)]
TRIANGLE = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]
TRIANGLE_NODE_TRANSLATION = (5.0, 0.0, 0.0)


def _flat(points) -> str:
    return ",".join(f"{c:g}" for p in points for c in p)


DEFAULTS = {
    "quad_vertices": f"*12 {{\n\t\t\ta: {_flat(QUAD)}\n\t\t}}",
    "quad_polygons": "*4 {\n\t\t\ta: 0,1,2,-4\n\t\t}",
    "root_indexes": "*2 {\n\t\t\ta: 0,1\n\t\t}",
    "root_weights": "*2 {\n\t\t\ta: 1,1\n\t\t}",
    "tip_indexes": "*2 {\n\t\t\ta: 2,3\n\t\t}",
    "tip_weights": "*2 {\n\t\t\ta: 1,1\n\t\t}",
    "key_values": "*2 {\n\t\t\ta: 0,90\n\t\t}",
    "tip_bone_connection": 'C: "OO",301,502',
    "unit_scale": "1",
    "texture_objects": "",
    "texture_connections": "",
}

# A diffuse texture on the red material, its file named relative to the FBX (the
# absolute path is the author's machine's, as in real files).
TEXTURE_FIELDS = {
    "texture_objects": """	Texture: 700, "Texture::checker", "" {
		Type: "TextureVideoClip"
		Version: 202
		TextureName: "Texture::checker"
		FileName: "C:/Users/someone/textures/checker.png"
		RelativeFilename: "checker.png"
	}
	Video: 710, "Video::checker", "Clip" {
		Type: "Clip"
		FileName: "C:/Users/someone/textures/checker.png"
		RelativeFilename: "checker.png"
	}
""",
    "texture_connections": """	C: "OO",710,700
	C: "OP",700,400,"DiffuseColor"
""",
}


def fbx_text(**fields) -> str:
    f = {**DEFAULTS, **fields}
    return f"""; FBX 7.4.0 project file
FBXHeaderExtension:  {{
	FBXHeaderVersion: 1003
	FBXVersion: 7400
	Creator: "skincli tests"
}}
GlobalSettings:  {{
	Version: 1000
	Properties70:  {{
		P: "UpAxis", "int", "Integer", "",1
		P: "UpAxisSign", "int", "Integer", "",1
		P: "FrontAxis", "int", "Integer", "",2
		P: "FrontAxisSign", "int", "Integer", "",1
		P: "CoordAxis", "int", "Integer", "",0
		P: "CoordAxisSign", "int", "Integer", "",1
		P: "UnitScaleFactor", "double", "Number", "",{f["unit_scale"]}
		P: "TimeMode", "enum", "", "",6
	}}
}}
Objects:  {{
	Geometry: 100, "Geometry::quad", "Mesh" {{
		Vertices: {f["quad_vertices"]}
		PolygonVertexIndex: {f["quad_polygons"]}
		GeometryVersion: 124
		LayerElementNormal: 0 {{
			Version: 101
			Name: ""
			MappingInformationType: "ByPolygonVertex"
			ReferenceInformationType: "Direct"
			Normals: *12 {{
				a: 0,0,1,0,0,1,0,0,1,0,0,1
			}}
		}}
		LayerElementUV: 0 {{
			Version: 101
			Name: "map1"
			MappingInformationType: "ByPolygonVertex"
			ReferenceInformationType: "IndexToDirect"
			UV: *8 {{
				a: 0,0,1,0,1,1,0,1
			}}
			UVIndex: *4 {{
				a: 0,1,2,3
			}}
		}}
		LayerElementMaterial: 0 {{
			Version: 101
			Name: ""
			MappingInformationType: "AllSame"
			ReferenceInformationType: "IndexToDirect"
			Materials: *1 {{
				a: 0
			}}
		}}
		Layer: 0 {{
			Version: 100
			LayerElement:  {{
				Type: "LayerElementNormal"
				TypedIndex: 0
			}}
			LayerElement:  {{
				Type: "LayerElementUV"
				TypedIndex: 0
			}}
			LayerElement:  {{
				Type: "LayerElementMaterial"
				TypedIndex: 0
			}}
		}}
	}}
	Geometry: 110, "Geometry::triangle", "Mesh" {{
		Vertices: *9 {{
			a: {_flat(TRIANGLE)}
		}}
		PolygonVertexIndex: *3 {{
			a: 0,1,-3
		}}
		GeometryVersion: 124
	}}
	Model: 200, "Model::quad", "Mesh" {{
		Version: 232
	}}
	Model: 210, "Model::triangle", "Mesh" {{
		Version: 232
		Properties70:  {{
			P: "Lcl Translation", "Lcl Translation", "", "A",{_flat([TRIANGLE_NODE_TRANSLATION])}
		}}
	}}
	Model: 300, "Model::root", "LimbNode" {{
		Version: 232
	}}
	Model: 301, "Model::tip", "LimbNode" {{
		Version: 232
		Properties70:  {{
			P: "Lcl Translation", "Lcl Translation", "", "A",0,1,0
		}}
	}}
	Material: 400, "Material::red", "" {{
		Version: 102
		ShadingModel: "phong"
		Properties70:  {{
			P: "DiffuseColor", "Color", "", "A",1,0,0
		}}
	}}
	Deformer: 500, "Deformer::skin", "Skin" {{
		Version: 101
	}}
	Deformer: 501, "SubDeformer::root_cluster", "Cluster" {{
		Version: 100
		Indexes: {f["root_indexes"]}
		Weights: {f["root_weights"]}
		Transform: *16 {{
			a: {IDENTITY}
		}}
		TransformLink: *16 {{
			a: {IDENTITY}
		}}
	}}
	Deformer: 502, "SubDeformer::tip_cluster", "Cluster" {{
		Version: 100
		Indexes: {f["tip_indexes"]}
		Weights: {f["tip_weights"]}
		Transform: *16 {{
			a: {DOWN_ONE}
		}}
		TransformLink: *16 {{
			a: {UP_ONE}
		}}
	}}
{f["texture_objects"]}	AnimationStack: 600, "AnimStack::turn", "" {{
		Properties70:  {{
			P: "LocalStart", "KTime", "Time", "",0
			P: "LocalStop", "KTime", "Time", "",{KTIME_PER_SECOND}
		}}
	}}
	AnimationLayer: 601, "AnimLayer::BaseLayer", "" {{
	}}
	AnimationCurveNode: 602, "AnimCurveNode::R", "" {{
		Properties70:  {{
			P: "d|X", "Number", "", "A",0
			P: "d|Y", "Number", "", "A",0
			P: "d|Z", "Number", "", "A",0
		}}
	}}
	AnimationCurve: 603, "AnimCurve::", "" {{
		Default: 0
		KeyVer: 4009
		KeyTime: *2 {{
			a: 0,{KTIME_PER_SECOND}
		}}
		KeyValueFloat: {f["key_values"]}
		KeyAttrFlags: *1 {{
			a: 4
		}}
		KeyAttrDataFloat: *4 {{
			a: 0,0,0,0
		}}
		KeyAttrRefCount: *1 {{
			a: 2
		}}
	}}
}}
Connections:  {{
	C: "OO",200,0
	C: "OO",100,200
	C: "OO",400,200
	C: "OO",210,0
	C: "OO",110,210
	C: "OO",300,0
	C: "OO",301,300
	C: "OO",500,100
	C: "OO",501,500
	C: "OO",502,500
	C: "OO",300,501
	{f["tip_bone_connection"]}
	C: "OO",601,600
	C: "OO",602,601
	C: "OP",602,301,"Lcl Rotation"
	C: "OP",603,602,"d|Z"
{f["texture_connections"]}}}
"""


def write_fbx(path, **fields):
    path.write_text(fbx_text(**fields))
    return path
