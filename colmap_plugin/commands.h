#pragma once
// Entry points of the hddnet_colmap commands: argv[0] is the command name.
namespace hddnet {
int RunFeatureExtractor(int argc, char** argv);
int RunGenerateScene(int argc, char** argv);
int RunModelInfo(int argc, char** argv);
int RunModelInit(int argc, char** argv);
int RunExhaustiveMatcher(int argc, char** argv);
int RunMatchesImporter(int argc, char** argv);
int RunSequentialMatcher(int argc, char** argv);
int RunRetrievalMatcher(int argc, char** argv);
int RunMapperCommand(int argc, char** argv);
int RunModelAnalyzerCommand(int argc, char** argv);
int RunLocalizationSplit(int argc, char** argv);
int RunPointTriangulatorCommand(int argc, char** argv);
int RunSetIntrinsics(int argc, char** argv);
int RunPairsFromRetrieval(int argc, char** argv);
int RunPairsFromCovisibility(int argc, char** argv);
int RunLocalizer(int argc, char** argv);
int RunLocalizationEvaluator(int argc, char** argv);
int RunDrawKeypoints(int argc, char** argv);
int RunDrawMatches(int argc, char** argv);
int RunExportEth(int argc, char** argv);
int RunExportFeatures(int argc, char** argv);
int RunExportMatches(int argc, char** argv);
int RunImportFeatures(int argc, char** argv);
int RunImportMatches(int argc, char** argv);
int RunDatabaseMerger(int argc, char** argv);
int RunFeatureCutter(int argc, char** argv);
}  // namespace hddnet
