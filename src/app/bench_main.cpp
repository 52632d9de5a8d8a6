#include "bench_command.h"

int main(int argc, char** argv) { return handeye::app::RunHandeyeBench(argc, argv); }
