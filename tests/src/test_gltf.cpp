// Fragments as one animated glTF binary: read back by assimp (nodes, meshes, materials, the embedded
// normal map, keyframe counts, the last keyframe equal to the final poses, vertices where they
// were), checked by the Khronos validator when it installed, and bad input refused by name.
#include <cleave/gltf.hpp>
#include <cleave/mesh/io.hpp>

#include "shattered.hpp"
#include "test_support.hpp"

#include <assimp/Importer.hpp>
#include <assimp/scene.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>

using namespace cleave;

namespace {

const volume::ShatterResult& bunny12() {
  static const volume::ShatterResult result = test::shatterBunny(12, 1);
  return result;
}

std::vector<GltfFragment> fragments() { return gltfFragments(bunny12()); }

// 30 frames at 60 fps: every fragment flies out from the middle under gravity, spinning.
std::vector<std::vector<RigidPose>> flight(const std::vector<GltfFragment>& fr) {
  std::vector<std::vector<RigidPose>> frames(30);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const double t = double(k) / 60.0;
    for (std::size_t f = 0; f < fr.size(); ++f) {
      RigidPose p;
      p.position = fr[f].centroid + t * 2.0 * fr[f].centroid + mesh::Vec3(0, -4.905 * t * t, 0);
      p.rotation = Eigen::AngleAxisd(3.0 * t * double(f + 1), mesh::Vec3(1, double(f % 3), 0.5).normalized());
      frames[k].push_back(p);
    }
  }
  return frames;
}

} // namespace

TEST(Gltf, AnimatedFragmentsReadBackThroughAssimp) {
  const auto fr = fragments();
  const auto frames = flight(fr);
  const auto dir = test::scratch("gltf");
  ASSERT_TRUE(writeGlb(fr, frames, dir / "bunny.glb").isOk());
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile((dir / "bunny.glb").string(), 0);
  ASSERT_NE(scene, nullptr) << importer.GetErrorString();
  // A node per fragment, each with its outer and its fracture primitive (assimp: two meshes).
  std::map<std::string, const aiNode*> nodes;
  std::function<void(const aiNode*)> walk = [&](const aiNode* n) {
    nodes[n->mName.C_Str()] = n;
    for (unsigned c = 0; c < n->mNumChildren; ++c) walk(n->mChildren[c]);
  };
  walk(scene->mRootNode);
  std::size_t caps = 0, triangles = 0;
  for (std::size_t f = 0; f < fr.size(); ++f) {
    ASSERT_TRUE(nodes.count("fragment " + std::to_string(f))) << f;
    const aiNode* n = nodes["fragment " + std::to_string(f)];
    EXPECT_EQ(n->mNumMeshes, 2u) << f;
    for (std::size_t t = 0; t < fr[f].mesh->triangleCount(); ++t) caps += fr[f].cap[t];
    triangles += fr[f].mesh->triangleCount();
  }
  std::size_t read_triangles = 0, read_caps = 0;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    read_triangles += scene->mMeshes[m]->mNumFaces;
    if (scene->mMeshes[m]->HasTextureCoords(0)) read_caps += scene->mMeshes[m]->mNumFaces;
  }
  EXPECT_EQ(read_triangles, triangles);
  EXPECT_EQ(read_caps, caps);
  EXPECT_GE(scene->mNumMaterials, 2u);
  EXPECT_EQ(scene->mNumTextures, 1u); // the normal map, embedded
  // One animation: per node 30 translation and 30 rotation keys; the last equal the final poses.
  ASSERT_EQ(scene->mNumAnimations, 1u);
  const aiAnimation* anim = scene->mAnimations[0];
  ASSERT_EQ(anim->mNumChannels, fr.size());
  double worst = 0;
  for (unsigned c = 0; c < anim->mNumChannels; ++c) {
    const aiNodeAnim* ch = anim->mChannels[c];
    const std::string name = ch->mNodeName.C_Str();
    const std::size_t f = std::stoul(name.substr(name.find(' ') + 1));
    ASSERT_EQ(ch->mNumPositionKeys, 30u);
    ASSERT_EQ(ch->mNumRotationKeys, 30u);
    // glTF is y up: the file holds the world's (x, y, z) as (x, z, -y), and rotations turned likewise.
    const RigidPose& last = frames.back()[f];
    const aiVector3D p = ch->mPositionKeys[29].mValue;
    worst = std::max(worst, (mesh::Vec3(p.x, -p.z, p.y) - last.position).norm());
    const aiQuaternion q = ch->mRotationKeys[29].mValue;
    const Eigen::Quaterniond got(q.w, q.x, -q.z, q.y);
    EXPECT_NEAR(std::abs(got.dot(last.rotation)), 1.0, 1e-6) << f;
  }
  EXPECT_LT(worst, 1e-5);
  // At rest (frame 0 is the start), node transform × stored vertex = the fragment's own vertex, turned
  // y up.
  const aiNode* n0 = nodes["fragment 0"];
  const aiMesh* m0 = scene->mMeshes[n0->mMeshes[0]];
  const aiVector3D v = n0->mTransformation * m0->mVertices[0];
  double nearest = 1e30;
  for (const mesh::Vec3& u : fr[0].mesh->vertices) nearest = std::min(nearest, (u - mesh::Vec3(v.x, -v.z, v.y)).norm());
  EXPECT_LT(nearest, 1e-5);
  // Through cleave's own reader, which knows glTF is y up, the fragments stand as they were.
  auto back = mesh::loadMesh(dir / "bunny.glb");
  ASSERT_TRUE(back.isOk()) << back.status().message();
  EXPECT_EQ(back->report.frame.up_axis, 'y');
  mesh::Aabb written, read;
  for (const GltfFragment& g : fr)
    for (const mesh::Vec3& u : g.mesh->vertices) written.extend(u);
  for (const mesh::Vec3& u : back->mesh.vertices) read.extend(u);
  EXPECT_LT((written.min - read.min).norm() + (written.max - read.max).norm(), 1e-5);
}

// Blender, the tool the users open the event in, plays it upright: a drop along the world's z falls
// along Blender's z (Blender is z up; its glTF importer turns glTF's y up into it). Skips without
// blender.
TEST(Gltf, BlenderPlaysADropUpright) {
  if (std::system("command -v blender >/dev/null 2>&1") != 0) GTEST_SKIP() << "blender is not installed";
  const auto fr = fragments();
  // 60 frames: every fragment drops 10 m along z and stops at the ground, turning about z.
  std::vector<std::vector<RigidPose>> frames(60);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const double t = double(k) / 59.0;
    for (std::size_t f = 0; f < fr.size(); ++f) {
      RigidPose p;
      p.position = fr[f].centroid + mesh::Vec3(0, 0, 10.0 * (1.0 - t * t));
      p.rotation = Eigen::AngleAxisd(0.5 * t, mesh::Vec3::UnitZ());
      frames[k].push_back(p);
    }
  }
  const auto dir = test::scratch("gltf_blender");
  ASSERT_TRUE(writeGlb(fr, frames, dir / "drop.glb").isOk());
  // Debian 12's Blender 3.4 importer uses numpy.bool, which its numpy no longer has.
  const std::string script = "import bpy, numpy\n"
                             "numpy.bool = bool\n"
                             "bpy.ops.import_scene.gltf(filepath='" +
                             (dir / "drop.glb").string() +
                             "')\n"
                             "o = bpy.data.objects['fragment 0']\n"
                             "out = open('" +
                             (dir / "poses.txt").string() +
                             "', 'w')\n"
                             "for frame in (0, 60):\n"
                             "    bpy.context.scene.frame_set(frame)\n"
                             "    p = o.matrix_world.translation\n"
                             "    out.write('%.6f %.6f %.6f\\n' % (p.x, p.y, p.z))\n"
                             "out.close()\n";
  test::writeText(dir / "import.py", script);
  const std::string cmd = "blender -b --factory-startup --python '" + (dir / "import.py").string() + "' > '" +
                          (dir / "blender.log").string() + "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << test::readText(dir / "blender.log");
  std::istringstream poses(test::readText(dir / "poses.txt"));
  mesh::Vec3 first, last;
  ASSERT_TRUE(poses >> first.x() >> first.y() >> first.z() >> last.x() >> last.y() >> last.z())
      << test::readText(dir / "blender.log");
  std::cout << "fragment 0 in Blender: (" << first.transpose() << ") at frame 0, (" << last.transpose()
            << ") at frame 60; written from (" << frames.front()[0].position.transpose() << ") to ("
            << frames.back()[0].position.transpose() << ")\n";
  // Blender's frame is the world's: the fall is along z, 10 m, and x and y stay.
  EXPECT_NEAR(first.z() - last.z(), 10.0, 1e-3);
  EXPECT_NEAR((first - frames.front()[0].position).norm(), 0.0, 1e-4);
  EXPECT_NEAR((last - frames.back()[0].position).norm(), 0.0, 1e-4);
}

TEST(Gltf, KhronosValidatorFindsNoErrors) {
  const std::filesystem::path validator =
      std::filesystem::path(CLEAVE_BINARY_DIR) / "tools/node_modules/gltf-validator";
  if (!std::filesystem::exists(validator / "package.json") || std::system("command -v node >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "gltf-validator is not installed (.ci/bootstrap installs it from npm when it can)";
  const auto fr = fragments();
  const auto dir = test::scratch("gltf_validate");
  ASSERT_TRUE(writeGlb(fr, flight(fr), dir / "animated.glb").isOk());
  ASSERT_TRUE(writeGlb(fr, {}, dir / "static.glb").isOk());
  for (const char* name : {"animated.glb", "static.glb"}) {
    const std::string script =
        "const v = require('" + validator.string() +
        "'); const fs = require('fs');"
        "v.validateBytes(new Uint8Array(fs.readFileSync('" +
        (dir / name).string() +
        "'))).then(r => {"
        "console.log(JSON.stringify({errors: r.issues.numErrors, warnings: r.issues.numWarnings,"
        "messages: r.issues.messages.filter(m => m.severity <= 1).slice(0, 5)}));"
        "process.exit(r.issues.numErrors > 0 ? 1 : 0); }, e => { console.log(String(e)); process.exit(2); });";
    test::writeText(dir / "validate.js", script);
    const std::string cmd = "node '" + (dir / "validate.js").string() + "' > '" + (dir / "out.txt").string() + "' 2>&1";
    const int rc = std::system(cmd.c_str());
    std::cout << name << ": " << test::readText(dir / "out.txt");
    EXPECT_EQ(rc, 0) << test::readText(dir / "out.txt");
  }
}

TEST(Gltf, BadInputIsRefusedByName) {
  const auto fr = fragments();
  const auto dir = test::scratch("gltf_bad");
  auto frames = flight(fr);
  frames[3].pop_back();
  const Status short_frame = writeGlb(fr, frames, dir / "a.glb");
  EXPECT_EQ(short_frame.code(), ErrorCode::InvalidArgument);
  EXPECT_NE(short_frame.message().find("frame 3"), std::string::npos) << short_frame.message();
  frames = flight(fr);
  frames[5][2].position.x() = NAN;
  EXPECT_EQ(writeGlb(fr, frames, dir / "b.glb").code(), ErrorCode::NonFiniteInput);
  EXPECT_FALSE(std::filesystem::exists(dir / "a.glb"));
  EXPECT_FALSE(std::filesystem::exists(dir / "b.glb"));
  test::writeText(dir / "file", "x");
  const Status io = writeGlb(fr, {}, dir / "file" / "c.glb");
  EXPECT_FALSE(io.isOk());
  EXPECT_NE(io.message().find("c.glb"), std::string::npos) << io.message();
}
