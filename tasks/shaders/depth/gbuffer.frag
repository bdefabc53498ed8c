#version 450
// apeloop's depth-and-segmentation shader pack (see tasks/sensing.py): the geometry pass of
// SAPIEN's "minimal" pack with its lighting left out. It writes only the PositionSegmentation
// texture, in the same way (camera-space position in whole millimetres, truncated, and the
// per-scene id), so depth and labels match "minimal" bit for bit; lavapipe compiles it in a
// fraction of the time (the first picture of a process: 3.5 s -> 0.17 s).

layout(set = 0, binding = 0) uniform CameraBuffer {
  mat4 viewMatrix;
  mat4 projectionMatrix;
  mat4 viewMatrixInverse;
  mat4 projectionMatrixInverse;
  float width;
  float height;
} cameraBuffer;


layout(set = 1, binding = 0) uniform ObjectTransformBuffer {
  mat4 modelMatrix;
} objectTransformBuffer;

layout(set = 1, binding = 1) uniform ObjectDataBuffer {
  uvec4 segmentation;
  float transparency;
  int shadeFlat;
} objectDataBuffer;

layout(set = 2, binding = 0) uniform MaterialBuffer {
  vec4 emission;
  vec4 baseColor;
  float fresnel;
  float roughness;
  float metallic;
  float transmission;
  float ior;
  float transmissionRoughness;
  int textureMask;
  int padding1;
  vec4 textureTransforms[6];
} materialBuffer;

layout(set = 2, binding = 1) uniform sampler2D colorTexture;


struct PointLight {
  vec4 position;
  vec4 emission;
};

struct DirectionalLight {
  vec4 direction;
  vec4 emission;
};

struct SpotLight {
  vec4 position;
  vec4 direction;
  vec4 emission;
};

layout(set = 3, binding = 0) uniform SceneBuffer {
  vec4 ambientLight;
  DirectionalLight directionalLights[3];
  SpotLight spotLights[10];
  PointLight pointLights[10];
  SpotLight texturedLights[1];
} sceneBuffer;

layout(location = 0) in vec4 inPosition;
layout(location = 1) in vec2 inUV;
layout(location = 2) in flat uvec4 inSegmentation;

layout(location = 0) out ivec4 outPositionSegmentation;

void main() {
  float alpha;
  if ((materialBuffer.textureMask & 1) != 0) {
    alpha = texture(colorTexture, inUV * materialBuffer.textureTransforms[0].zw + materialBuffer.textureTransforms[0].xy).a;
  } else {
    alpha = materialBuffer.baseColor.a;
  }
  alpha *= (1.f - objectDataBuffer.transparency);
  if (alpha == 0) {
    discard;
  }
  outPositionSegmentation = ivec4(ivec3(inPosition * 1000), inSegmentation[1]);
}
