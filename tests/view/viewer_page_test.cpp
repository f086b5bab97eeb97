#include "view/viewer_page.h"

#include <gtest/gtest.h>

#include <regex>
#include <string>

namespace omla::view {

namespace {

nlohmann::json small_index() {
  return {
      {"store", "demo.zarr"},
      {"fps", 20},
      {"episodes_total", 3},
      {"steps_total", 412},
      {"tasks", {"pick up the cube", "stack the blocks"}},
      {"episodes", {{{"episode", 0}, {"task", 0}, {"length", 140}}, {{"episode", 1}, {"task", 1}, {"length", 272}}}}};
}

// The JSON the page's script reads (between `const OMLA_INDEX = ` and the end of its <script>).
std::string embedded_json(const std::string& html) {
  const std::string start = "const OMLA_INDEX = ";
  auto a = html.find(start);
  EXPECT_NE(a, std::string::npos);
  a += start.size();
  return html.substr(a, html.find(";</script>", a) - a);
}

}  // namespace

TEST(ViewerPage, TheHeaderNamesTheStoreAndCountsItsContents) {
  std::string html = viewer_page_html(small_index());
  EXPECT_EQ(html.rfind("<!doctype html>", 0), 0u);
  EXPECT_NE(html.find("<title>demo.zarr · omla view</title>"), std::string::npos);
  EXPECT_NE(html.find("<h1>demo.zarr</h1><span class=\"stats\">3 episodes · 412 steps · 2 tasks · 20 Hz</span>"),
            std::string::npos);
  EXPECT_EQ(html.find("read in place"), std::string::npos);
  EXPECT_EQ(html.find("class=\"notes\""), std::string::npos);  // no notes, no notes box

  auto foreign = small_index();
  foreign["foreign"] = true;
  foreign["notes"] = {"data/img: no chunk manifest"};
  foreign.erase("store");
  html = viewer_page_html(foreign);
  EXPECT_NE(html.find("<h1>store</h1>"), std::string::npos);  // a nameless index is called "store"
  EXPECT_NE(html.find("20 Hz · read in place (diffusion_policy layout)"), std::string::npos);
  EXPECT_NE(html.find("<div class=\"notes\"><div>data/img: no chunk manifest</div></div>"), std::string::npos);
}

TEST(ViewerPage, TheEmbeddedIndexReadsBackAsGivenEvenWhenItHoldsMarkup) {
  auto index = small_index();
  index["tasks"][1] = "close </script><script>alert(1)</script> the drawer";
  index["notes"] = {"a <b> & \"c\""};
  index["store"] = "<my store>";
  std::string html = viewer_page_html(index);
  // the </script> in the index cannot end the page's script early
  const std::string json = embedded_json(html);
  EXPECT_EQ(json.find("</"), std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(json), index);
  // text shown as markup is escaped
  EXPECT_NE(html.find("<h1>&lt;my store&gt;</h1>"), std::string::npos);
  EXPECT_NE(html.find("<div>a &lt;b&gt; &amp; &quot;c&quot;</div>"), std::string::npos);
  EXPECT_EQ(html.substr(0, html.find("<script>const OMLA_INDEX")).find("<my store>"), std::string::npos);
}

TEST(ViewerPage, AnIndexThatOpensACommentAndAScriptCannotStopThePagesScript) {
  // in a <script>, "<!--" then "<script" makes the parser skip the next "</script>": the page's own end tag
  // would no longer end the index, and the page's script would not run (an empty episode list in chromium)
  auto index = small_index();
  index["tasks"][0] = "open the <!--<script> drawer";
  const std::string json = embedded_json(viewer_page_html(index));
  EXPECT_EQ(json.find('<'), std::string::npos) << json;
  EXPECT_EQ(nlohmann::json::parse(json), index);
}

TEST(ViewerPage, ThePageNeedsNoNetwork) {
  std::string html = viewer_page_html(small_index());
  EXPECT_FALSE(std::regex_search(html, std::regex(R"((src|href)\s*=\s*["']?(https?:)?//)")))
      << "the page loads something remote";
  EXPECT_EQ(html.find("@import"), std::string::npos);
  // episodes load from the folder beside the page
  EXPECT_NE(html.find("'episodes/e' + pad(e) + '.js'"), std::string::npos);
}

}  // namespace omla::view
