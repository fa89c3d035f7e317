// hddnet_train: trains HDD-Net on synthetic pairs from a folder of natural images.
// All of the work is in the training library (training/trainer.h).
#include <iostream>
#include <string>
#include <vector>

#include "training/trainer.h"
#include "util/allocator.h"
#include "util/cpu_isa.h"
#include "util/error.h"

int main(int argc, char** argv) {
  // Before any allocation of note: keep freed pages (perf-anchors.md, training step cost).
  hddnet::ConfigureAllocatorForLargeTensors();
  try {
    hddnet::ApplyIsaCapToLibraries();  // before LibTorch's first use (util/cpu_isa.h)
    const std::vector<std::string> args(argv + 1, argv + argc);
    const hddnet::training::TrainCommandLine cl = hddnet::training::ParseTrainCommandLine(args);
    if (cl.help || args.empty()) {
      std::cout << hddnet::training::TrainUsage();
      return args.empty() ? 1 : 0;
    }
    if (cl.print_config) {
      std::cout << cl.options.ToText();
      return 0;
    }
    hddnet::training::Trainer trainer(cl.options);
    trainer.Run(cl.resume);
    return 0;
  } catch (const hddnet::Error& e) {
    std::cerr << "hddnet_train: error: " << e.what() << std::endl;
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "hddnet_train: unexpected error: " << e.what() << std::endl;
    return 2;
  }
}
