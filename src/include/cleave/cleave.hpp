/// @file cleave.hpp
/// @brief What an application needs to load, place, shatter and drop an object: one include.
///
/// - mesh::loadMesh (cleave/mesh/io.hpp) reads a file in its own axes and units;
/// - mesh::place (cleave/mesh/primitives.hpp) scales, turns and moves it into the world;
/// - Shatterer (cleave/shatterer.hpp) prepares it once and fractures it as often as asked;
/// - sim::toEventFragments and sim::simulateEvent (cleave/sim/event.hpp) drop the fragments;
/// - mesh::massProperties (cleave/mesh/mass_properties.hpp) gives volume, mass, centroid and inertia.
///
/// Scenes, rendering and glTF export have their own headers (cleave/scene.hpp, cleave/render.hpp,
/// cleave/gltf.hpp). Every header needs Eigen and the standard library only.
#pragma once

#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/shatterer.hpp>
#include <cleave/sim/event.hpp>
#include <cleave/sim/material.hpp>
