// Fuzzes the request decoding: a batch of results (a line of JSON, then bytes), parse_json (with
// its nesting limit) and then every decoder of a request body or a server answer, each from the
// same document. The first byte picks nothing: all decoders see every input.
#include <string>

#include "fuzz_util.h"
#include "grid/wire.h"
#include "server/http/codecs.h"
#include "util/parse.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    (void)yafrid::fuzz::work_dir();  // logging off
    std::string text(reinterpret_cast<const char*>(data), size);
    (void)yafrid::result_batch_from_body("prov-fuzz", text);  // a line of JSON, then bytes
    auto j = yafrid::parse_json(text, "request body");
    if (!j.ok()) return 0;
    (void)yafrid::project_request_from_json(*j);
    (void)yafrid::failure_report_from_json(*j);
    (void)yafrid::login_request_from_json(*j);
    (void)yafrid::token_request_from_json(*j);
    (void)yafrid::new_user_from_json(*j);
    (void)yafrid::user_change_from_json(*j);
    (void)yafrid::project_settings_from_json(*j);
    (void)yafrid::scene_manifest_from_json(*j);
    (void)yafrid::heartbeat_from_json(*j);
    (void)yafrid::call_for_proposals_from_json(*j);
    (void)yafrid::bid_set_from_json(*j, "prov-fuzz");
    (void)yafrid::provider_registration_from_json(*j);
    (void)yafrid::work_assignment_from_json(*j);
    (void)yafrid::region_from_json(*j, "region");
    (void)yafrid::unit_params_from_json(*j, "params");
    (void)yafrid::used_params_from_json(*j, "used");
    return 0;
}
