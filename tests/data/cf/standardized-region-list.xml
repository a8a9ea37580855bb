<?xml version="1.0"?>
<standardized_region_list>
  <version_number>1</version_number>
  <date>2026-01-01</date>
  <entry id="global"></entry>
</standardized_region_list>
