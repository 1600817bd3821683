// Friendly names for the generated OpenAPI types (src/api/schema.d.ts, `npm run gen:api`).
import type { components, paths } from "./schema";

type Schemas = components["schemas"];

export type Demo = Schemas["DemoPublic"];
export type DemoDetail = Schemas["DemoDetail"];
export type DemoSeries = Schemas["DemoSeries"];
export type DemoList = Schemas["DemoList"];
export type DemoUpdate = Schemas["DemoUpdate"];
export type DemoFilter = Schemas["DemoFilter"];
export type DatasetCreate = Schemas["DatasetCreate"];
export type Dataset = Schemas["DatasetPublic"];
export type ViewerInfo = Schemas["ViewerInfo"];
export type TagMode = Schemas["TagMode"];

/** The query parameters of GET /api/demos, exactly as the spec declares them. */
export type DemoListQuery = NonNullable<paths["/api/demos"]["get"]["parameters"]["query"]>;
