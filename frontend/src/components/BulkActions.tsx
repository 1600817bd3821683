import { useState } from "preact/hooks";
import { parseTagList } from "../api/listQuery";
import { useBlocked } from "../auth/useAuth";
import type { LeftOutReason } from "../api/types";
import { describeLeftOut } from "../library/datasetSelection";

export interface BulkHandlers {
  addTags: (tags: string[]) => void;
  removeTags: (tags: string[]) => void;
  exclude: (excluded: boolean) => void;
  viewIn3d: () => void;
  makeDataset: (name: string) => void;
  clearSelection: () => void;
}

export function BulkActions({
  selected,
  leftOut,
  total,
  busy,
  handlers,
}: {
  selected: number;
  /** Why each selected demo that cannot go into a dataset stays out (excluded, interrupted...). */
  leftOut: readonly LeftOutReason[];
  /** Demos matching the current filter (what a dataset gets with nothing selected). */
  total: number | null;
  busy: boolean;
  handlers: BulkHandlers;
}) {
  const [tagText, setTagText] = useState("");
  const [name, setName] = useState("");
  const tags = parseTagList(tagText);
  const none = selected === 0;
  // Curating (tags, exclusion, datasets, the 3D view's selection) needs the operator role.
  const blocked = useBlocked("operator");
  const off = busy || blocked !== null;
  const why = blocked ? `curating ${blocked}` : undefined;
  const going = selected - leftOut.length;
  const nothingToMake = !none && going <= 0;
  return (
    <section class="panel bulk" data-testid="bulk-actions">
      <span data-testid="selection-count">{none ? "No demos selected" : `${selected} selected`}</span>
      {!none && leftOut.length > 0 && (
        <span class="left-out" data-testid="selection-left-out">
          {describeLeftOut(leftOut)} will be left out of a dataset
        </span>
      )}
      {!none && (
        <button type="button" class="small" data-testid="clear-selection" onClick={handlers.clearSelection}>
          clear
        </button>
      )}
      <span class="group">
        <input
          data-testid="bulk-tag-input"
          placeholder="tag, tag"
          value={tagText}
          aria-label="tags to add or remove"
          onInput={(e) => setTagText(e.currentTarget.value)}
        />
        <button type="button" data-testid="bulk-add-tag" disabled={none || off || tags.length === 0} title={why} onClick={() => handlers.addTags(tags)}>
          Add tag
        </button>
        <button type="button" data-testid="bulk-remove-tag" disabled={none || off || tags.length === 0} title={why} onClick={() => handlers.removeTags(tags)}>
          Remove tag
        </button>
      </span>
      <span class="group">
        <button type="button" data-testid="bulk-exclude" disabled={none || off} title={why} onClick={() => handlers.exclude(true)}>
          Exclude
        </button>
        <button type="button" data-testid="bulk-include" disabled={none || off} title={why} onClick={() => handlers.exclude(false)}>
          Include
        </button>
      </span>
      <button type="button" data-testid="view-3d-button" disabled={none || off} title={blocked ? `choosing what the 3D view shows ${blocked}` : undefined} onClick={handlers.viewIn3d}>
        View in 3D
      </button>
      <span class="group">
        <input
          data-testid="dataset-name-input"
          placeholder="dataset name"
          maxLength={128}
          value={name}
          aria-label="dataset name"
          onInput={(e) => setName(e.currentTarget.value)}
        />
        <button
          type="button"
          class="primary"
          data-testid="make-dataset-button"
          disabled={off || name.trim() === "" || nothingToMake}
          onClick={() => handlers.makeDataset(name.trim())}
          title={
            why ??
            (none
              ? "From every demo matching the current filter"
              : nothingToMake
                ? "None of the selected demos can go into a dataset"
                : "From the selected demos, less those excluded, interrupted or in the trash")
          }
        >
          Make dataset {none ? `from filter${total !== null ? ` (${total})` : ""}` : `from ${Math.max(going, 0)}`}
        </button>
      </span>
    </section>
  );
}
