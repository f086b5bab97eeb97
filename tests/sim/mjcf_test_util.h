// Compiling MJCF text in the sim tests: the model a fragment or a whole model_xml() makes in MuJoCo.
#pragma once

#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <fstream>
#include <memory>
#include <string>

#include "tests/scratch_dir.h"

namespace omla::sim::test {

struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
using ModelPtr = std::unique_ptr<mjModel, ModelDeleter>;

// Compiles `xml` through a file in a scratch folder; null (and a test failure with MuJoCo's message) on an error.
inline ModelPtr compile_mjcf(const std::string& xml) {
  const std::string path = ::omla::test::process_scratch_dir("mjcf") + "/model.xml";
  std::ofstream(path) << xml;
  char error[1000] = "";
  ModelPtr m(mj_loadXML(path.c_str(), nullptr, error, sizeof error));
  if (!m) ADD_FAILURE() << "MuJoCo did not compile the model: " << error;
  return m;
}

}  // namespace omla::sim::test
